"""``ovgjax bench world``: a preset's world against the targets it is calibrated to.

Three parts, on the preset's validation split:

1. **Structure** (host only): rooms a house, room and navigable area, the
   rooms holding an episode's goal and their share of the house's rooms,
   goal instances an episode, the share of episodes with the goal in the
   start room, and the start-to-goal geodesic distances, beside MP3D's
   figures and the calibration's targets.
2. **The offline bound**: rooms (other than the start room) searched before
   one that holds the goal, in random order and in the order of the
   training houses' prior (``ovgjax.scene.stats.rooms_saved``).
3. **The online bounds** on ``--episodes`` episodes (0: skip): random
   subgoals, committed random, the prior oracle, the room oracle, the
   geodesic oracle and the frontier explorer, through ``ovgjax eval`` (its
   report, JSON and SR-by-distance PNG under ``OUT/eval``): SR, SPL, DTS,
   the paired difference against random with McNemar p, false-detection
   stops as a share of each agent's failures, and SR by distance bin,
   beside the paper's row of random node selection and the goals.

    ovgjax bench world [--preset mp3d-like] [--episodes 200] [--small-cameras] [--out results/bench/world]
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from ovgjax.bench import bench_parser
from ovgjax.benchmark import machine_info, markdown_table, write_json
from ovgjax.checks import (
    claim_out,
    count,
    fail_unwritable,
    fits_rollouts,
    nonneg_float,
    positive_int,
    seed_int,
    unit_interval,
)
from ovgjax.config import EPISODE, PAPER_RESULTS
from ovgjax.eval.agents import AGENTS, training_prior
from ovgjax.perception.detector import DETECTORS, detector_spec
from ovgjax.progress import Progress
from ovgjax.scene import PRESETS
from ovgjax.scene.episodes import generate_split, interleave
from ovgjax.scene.stats import rooms_saved, world_stats

BOUND_AGENTS = "random,committed-random,prior-oracle,room-oracle,room-path-oracle,oracle,frontier"
# MP3D's figures (the Matterport3D paper: 2,056 rooms in 90 buildings, over their floors; an
# episode keeps to one), HM3DSem's (2,421 labelled regions in 181 scenes, its v0.2 statistics),
# the paper's row of random node selection (Table III) and the calibration's targets.
MP3D_ROOMS = 22.8
HM3D_REGIONS = 13.4
# HM3DSem v0.2's goal instances in a region whose room type holds their category less than 0.15
# times on average (the generator's rule for a room that does not favour a class), over its
# labelled regions (room proposals; unlabelled ones left out): (the mean over the 21 categories,
# the share of all instances). Its room labels are votes of indicator objects (a bed votes for
# a bedroom), which lowers the figure for those categories by construction.
HM3D_UNFAVOURED = (0.103, 0.035)
TARGETS = {
    "goal_room_share": 0.15,
    "goal_in_start_room": 0.10,
    "geodesic_median_m": 5.5,
    "random_sr": (PAPER_RESULTS.ablation_random[0] * 100, 5.0),
    "random_dts_m": 5.0,
    "room_oracle_gain": 20.0,
    "oracle_sr": 60.0,
    "false_stop_share": 0.25,
}


def structure_rows(stats: dict, saved: dict) -> list[list]:
    bins = ", ".join(f"{k} {100 * v:.0f}%" for k, v in stats["distance_bins"].items())
    return [
        ["rooms a house", f"{stats['rooms_mean']:.1f} ({stats['rooms_min']}-{stats['rooms_max']})",
         f"MP3D {MP3D_ROOMS} a building, HM3DSem {HM3D_REGIONS} a scene", ""],
        ["room area m²", f"{stats['room_area_m2']:.0f}", "", ""],
        ["navigable area m²", f"{stats['navigable_m2']:.0f}", "", ""],
        ["rooms holding the goal", f"{stats['goal_rooms']:.2f}", "", ""],
        ["share of the rooms holding the goal", f"{stats['goal_room_share']:.3f}",
         f"<= {TARGETS['goal_room_share']}", _met(stats["goal_room_share"] <= TARGETS["goal_room_share"])],
        ["goal instances an episode", f"{stats['goal_instances']:.2f}", "", ""],
        ["goal instances in a room type not favouring them, a category (of all)",
         f"{100 * stats['goal_unfavoured']:.1f}% ({100 * stats['goal_unfavoured_of_instances']:.1f}%)",
         f"HM3DSem {100 * HM3D_UNFAVOURED[0]:.1f}% ({100 * HM3D_UNFAVOURED[1]:.1f}%)", ""],
        ["goal in the start room", f"{100 * stats['goal_in_start_room']:.1f}%",
         f"<= {100 * TARGETS['goal_in_start_room']:.0f}%",
         _met(stats["goal_in_start_room"] <= TARGETS["goal_in_start_room"])],
        ["geodesic mean / median m", f"{stats['geodesic_mean_m']:.2f} / {stats['geodesic_median_m']:.2f}",
         f"median >= {TARGETS['geodesic_median_m']}",
         _met(stats["geodesic_median_m"] >= TARGETS["geodesic_median_m"])],
        ["geodesic quartiles m", f"{stats['geodesic_q25_m']:.2f} - {stats['geodesic_q75_m']:.2f}", "", ""],
        ["episodes by distance bin", bins, "", ""],
        ["rooms searched first, random order", f"{saved['random_order']:.2f}", "", ""],
        ["rooms searched first, the prior's order", f"{saved['prior_order']:.2f}", "", ""],
        ["rooms saved by the prior's order", f"{saved['rooms_saved']:.2f}", "", ""],
    ]  # fmt: skip


def _met(ok: bool) -> str:
    return "met" if ok else "missed"


def online_rows(doc: dict) -> tuple[list[list], list[list], dict]:
    """(agent rows, goal rows, the goals' figures, the distance bins) from ``ovgjax eval``'s JSON."""
    summaries, paired = doc["summaries"], doc["paired"].get("random", {})
    rows, bins = [], None
    for name, s in summaries.items():
        o = s["overall"]
        causes = s.get("failures", {}).get("overall")  # the frontier explorer keeps no causes
        failed = sum(causes.values()) if causes else round(o["episodes"] * (1 - o["sr"][0]))
        false_stops = causes.get("stopped at a false detection", 0) if causes else None
        p = paired.get(name)
        bins = bins or list(s["per_distance"])
        rows.append(
            [
                name,
                o["episodes"],
                f"{100 * o['sr'][0]:.1f} ± {100 * o['sr'][1]:.1f}",
                f"{100 * o['spl'][0]:.1f}",
                f"{o['dts_m'][0]:.2f}",
                "-" if p is None else f"{100 * p['sr'][0]:+.1f} ± {100 * p['sr'][1]:.1f}",
                "-" if p is None else f"{p['mcnemar']['p']:.2g}",
                "-"
                if false_stops is None
                else f"{false_stops} / {failed}" + (f" ({false_stops / failed:.0%})" if failed else ""),
                *(
                    f"{100 * s['per_distance'][b]['sr'][0]:.0f} ({s['per_distance'][b]['episodes']})"
                    if b in s["per_distance"]
                    else "-"
                    for b in bins
                ),
            ]
        )
    got = {}
    if "random" in summaries:
        r = summaries["random"]
        failed = sum(r["failures"]["overall"].values())
        got["random_sr"] = 100 * r["overall"]["sr"][0]
        got["random_dts_m"] = r["overall"]["dts_m"][0]
        got["false_stop_share"] = r["failures"]["overall"].get("stopped at a false detection", 0) / max(failed, 1)
    if "room-oracle" in paired:
        diff, half = paired["room-oracle"]["sr"]
        got["room_oracle_gain"] = 100 * diff
        got["room_oracle_gain_excludes_0"] = diff - half > 0
    if "oracle" in summaries:
        got["oracle_sr"] = 100 * summaries["oracle"]["overall"]["sr"][0]
    sr, tol = TARGETS["random_sr"]
    goals = []
    if "random_sr" in got:
        goals.append(
            [
                "random subgoals' SR",
                f"{got['random_sr']:.1f}",
                f"{sr:.1f} ± {tol:g} (the paper's 19.7)",
                _met(abs(got["random_sr"] - sr) <= tol),
            ]
        )
        goals.append(
            [
                "random subgoals' DTS m",
                f"{got['random_dts_m']:.2f}",
                f">= {TARGETS['random_dts_m']} (the paper's {PAPER_RESULTS.ablation_random_dts_m})",
                _met(got["random_dts_m"] >= TARGETS["random_dts_m"]),
            ]
        )
        goals.append(
            [
                "false-detection stops, share of random's failures",
                f"{got['false_stop_share']:.0%}",
                f"<= {TARGETS['false_stop_share']:.0%}",
                _met(got["false_stop_share"] <= TARGETS["false_stop_share"]),
            ]
        )
    if "room_oracle_gain" in got:
        goals.append(
            [
                "room oracle minus random, SR points",
                f"{got['room_oracle_gain']:+.1f}",
                f">= +{TARGETS['room_oracle_gain']:g}, interval excluding 0",
                _met(got["room_oracle_gain"] >= TARGETS["room_oracle_gain"] and got["room_oracle_gain_excludes_0"]),
            ]
        )
    if "oracle_sr" in got:
        goals.append(["geodesic oracle's SR", f"{got['oracle_sr']:.1f}", f">= {TARGETS['oracle_sr']:g}",
                      _met(got["oracle_sr"] >= TARGETS["oracle_sr"])])  # fmt: skip
    return rows, goals, got, bins


def varied(preset, house: list[str], geodesic_ratio: float | None):
    """``preset`` with ``KEY=VALUE`` house settings and a ratio filter replaced;
    ValueError naming a bad one."""
    fields = {f.name: f for f in dataclasses.fields(preset.house)}
    changes = {}
    for spec in house:
        key, sep, value = spec.partition("=")
        if not sep or key not in fields:
            raise ValueError(f"--house {spec!r}: take KEY=VALUE with KEY of {', '.join(fields)}")
        old = getattr(preset.house, key)
        try:
            changes[key] = tuple(float(v) for v in value.split(",")) if isinstance(old, tuple) else type(old)(value)
        except ValueError:
            kind = {int: "an integer", float: "a number"}.get(type(old), "a list of numbers")
            raise ValueError(f"--house {spec!r}: {value!r} is not {kind}") from None
    house = dataclasses.replace(preset.house, **changes)  # HouseConfig checks the ranges
    ratio = preset.geodesic_ratio if geodesic_ratio is None else geodesic_ratio
    if changes or ratio != preset.geodesic_ratio:
        return dataclasses.replace(preset, name=f"{preset.name} (varied)", house=house, geodesic_ratio=ratio)
    return preset


def _parser():
    parser = bench_parser("world", __doc__, "results/bench/world", out_help="folder of world.json and eval/")
    parser.add_argument("--preset", default="mp3d-like", choices=sorted(PRESETS), help="the world to measure")
    parser.add_argument("--episodes", type=count, default=200, help="online episodes an agent (0: structure only)")
    parser.add_argument("--agents", default=BOUND_AGENTS, help=f"online agents, of {', '.join(AGENTS)}")
    parser.add_argument("--max-steps", type=positive_int, default=None, help="default: the preset's (500)")
    parser.add_argument("--batch", type=positive_int, default=64, help="environments per rollout")
    parser.add_argument("--small-cameras", action="store_true", help="64x48 front, 16x24 panorama views")
    parser.add_argument("--detector", default="realistic", choices=sorted(DETECTORS), help="ovgjax eval --detector")
    parser.add_argument("--detector-fp", type=unit_interval, default=None, help="ovgjax eval --detector-fp")
    parser.add_argument(
        "--house",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="vary the preset's house settings (HouseConfig), e.g. min_rooms=10 (repeatable)",
    )
    parser.add_argument(
        "--geodesic-ratio", type=nonneg_float, default=None, help="vary the preset's ratio filter (0: off)"
    )
    parser.add_argument("--workers", type=positive_int, default=1, help="processes generating the houses")
    parser.add_argument("--seed", type=seed_int, default=0, help="the rollouts' seed")
    return parser


def _online(parser, args, agents: list[str], preset, episodes, houses, out: Path) -> dict:
    """Every agent of ``agents`` on ``args.episodes`` validation episodes
    (``ovgjax.eval.evaluate`` into ``out/eval``), printed against the paper's
    random node selection and the targets; the part of world.json it fills."""
    from ovgjax.eval.evaluation import EvalConfig, evaluate, select_episodes
    from ovgjax.rollout import ProgramTooLarge
    from ovgjax.scene.episodes import under_success_rule

    max_steps = args.max_steps or preset.max_steps
    fits_rollouts(parser, max_steps, args.batch)
    eval_out = claim_out(parser, out / "eval")
    try:
        eps, eval_houses = under_success_rule(interleave(episodes), houses, EPISODE.success_rule)
    except ValueError as err:
        parser.error(f"{preset.name} validation episodes: {err}")
    config = EvalConfig(
        agents=tuple(agents),
        models={},
        max_steps=max_steps,
        batch=args.batch,
        small_cameras=args.small_cameras,
        detector=args.detector,
        detector_spec=detector_spec(args.detector, false_positive_rate=args.detector_fp),
        seed=args.seed,
        title=f"{args.preset} val",
    )
    t1 = time.perf_counter()
    meta = {"preset": args.preset, "split": "val", "args": vars(args)}
    try:
        ev = evaluate(config, select_episodes(eps, args.episodes), eval_houses, preset, eval_out, meta,
                      f"{args.preset}: SR by distance")  # fmt: skip
    except ProgramTooLarge as err:
        parser.exit(2, f"{parser.prog}: --batch {args.batch}: {err}; lower --batch\n")
    rows, goals, got, bins = online_rows(ev)
    print(f"\nOnline bounds, {args.episodes} episodes, {ev['max_steps']} steps ({time.perf_counter() - t1:.0f} s):\n")
    head = ["agent", "episodes", "SR %", "SPL %", "DTS m", "SR - random", "McNemar p", "false stops / failures"]
    print(markdown_table(head + [f"SR {b}" for b in bins], rows))
    paper = PAPER_RESULTS.ablation_random
    print(f"\nThe paper's random node selection (Table III): SR {100 * paper[0]:.1f}, SPL {100 * paper[1]:.1f}, "
          f"DTS {PAPER_RESULTS.ablation_random_dts_m} m\n")  # fmt: skip
    print(markdown_table(["goal", "measured", "target", ""], goals))
    return {
        "config": dataclasses.asdict(config),
        "figures": got,
        "goals": goals,
        "rows": rows,
        "eval": str(out / "eval"),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = _parser()
    args = parser.parse_args(argv)
    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    bad = [a for a in agents if a not in AGENTS]
    if bad or not agents:
        parser.error(f"--agents {args.agents!r}: choose from {', '.join(AGENTS)}")
    fail_unwritable(parser, "--out", Path(args.out))
    out = Path(args.out)
    try:
        preset = varied(PRESETS[args.preset], args.house, args.geodesic_ratio)
    except ValueError as err:
        parser.error(str(err))
    t0 = time.perf_counter()
    bar = Progress(preset.val_houses, f"{preset.name} validation houses", waiting="generating")
    episodes, houses, gen = generate_split(preset, "val", lambda d, t, m: bar.update(d), workers=args.workers)
    bar.close()
    print(f"  {len(episodes)} episodes in {time.perf_counter() - t0:.0f} s; the prior of {preset.train_houses} "
          "training houses ...", flush=True)  # fmt: skip
    prior = training_prior(preset, args.workers)
    stats = world_stats(episodes, houses)
    saved = rooms_saved(episodes, houses, prior)
    print(f"\n{preset.name} validation, {stats['houses']} houses, {stats['episodes']} episodes:\n")
    print(markdown_table(["", preset.name, "MP3D / target", ""], structure_rows(stats, saved)))
    doc = {
        "preset": preset.name,
        "house_config": {k: getattr(preset.house, k) for k in preset.house.__dataclass_fields__},
        "geodesic_ratio": preset.geodesic_ratio,
        "structure": stats,
        "offline": saved,
        "targets": TARGETS,
        "generate": gen,
        "machine": machine_info(),
    }
    write_json(out / "world.json", doc)  # the structure is kept if the online part is cut short
    if args.episodes:
        doc["online"] = _online(parser, args, agents, preset, episodes, houses, out)
    doc["seconds"] = time.perf_counter() - t0
    write_json(out / "world.json", doc)
    print(f"\nwrote {out / 'world.json'}")
    return doc


if __name__ == "__main__":
    main()
