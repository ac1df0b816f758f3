"""``ovgjax eval``: OVG-Nav and its baselines on an episode set, clean and noisy."""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from ovgjax.cli.checks import (
    RENDERER_HELP,
    claim_out,
    count,
    fail_unwritable,
    fits_memory,
    positive_int,
    renderer,
    seed_int,
    unit_interval,
)
from ovgjax.config import DECIDE_SHARE, EPISODE, SUCCESS_RULES
from ovgjax.eval import keep_ovg_agent, markdown_report, paired_comparisons, run_episodes, summarise
from ovgjax.eval.agents import (
    AGENTS,
    NO_MODEL,
    ROOM_AGENTS,
    RoomKnowledge,
    agent_groups,
    make_agents,
    model_folders,
    parse_variants,
    per_agent,
    training_prior,
)
from ovgjax.files import write_atomic, write_json
from ovgjax.model.io import load_model
from ovgjax.nav.odometry import ODOMETRY_KINDS, make_odometry
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.detector import DETECTORS
from ovgjax.perception.text import text_table
from ovgjax.progress import Progress
from ovgjax.rollout import agent_steps, field_shape, fit_boxes
from ovgjax.scene.episodes import PRESETS, generate_split, interleave, prepare_houses, stratify, under_success_rule
from ovgjax.scene.habitat import check_in_houses, load_episodes


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ovgjax eval",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description=__doc__.split("\n")[0].replace("``", ""),
    )
    parser.add_argument("--preset", default="tiny", choices=sorted(PRESETS), help="episode preset")
    parser.add_argument("--split", default="val", choices=("train", "val"), help="which split of the preset")
    parser.add_argument(
        "--episodes",
        default=None,
        metavar="FILE",
        help="evaluate the episodes of FILE (ovgjax generate episodes, or Habitat's ObjectNav v1 layout "
        "with scene_id .../house_NNNNNNN; .json or .json.gz) instead of the preset's --split",
    )
    parser.add_argument(
        "--trust-file",
        action="store_true",
        help="with --episodes: take the file's distances, goals and view points as they are (default: each is "
        "checked against the regenerated house and a disagreement refused); the report says so",
    )
    parser.add_argument("--agents", default="ovgnav,random", help=f"comma-separated, of {', '.join(AGENTS)}")
    parser.add_argument(
        "--model",
        default="results/train/tiny",
        help="OVGNet folder (ovgjax train --out); comma-separated folders (training seeds) are "
        "pooled, episode e run with model e mod k",
    )
    parser.add_argument("--model-commonsense-only", default=None, help="OVGNet trained with --no-visual (or several)")
    parser.add_argument("--model-visual-only", default=None, help="OVGNet trained with --no-commonsense (or several)")
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=MODELS",
        help="one more OVG-Nav agent called NAME with its own OVGNet folder(s), run on the same "
        "episodes in the same program (repeatable), e.g. a model option compared on online NRS",
    )
    parser.add_argument(
        "--settings", default="clean", help="comma-separated: clean, noisy (noise x1 + visual odometry)"
    )
    parser.add_argument(
        "--odometry",
        default="depth",
        choices=ODOMETRY_KINDS,
        help="the noisy setting's pose estimator: depth (ICP of the depth frames, on the device) or the "
        "keypoint estimators on the host, sift or orb (its reference)",
    )
    parser.add_argument(
        "--max-episodes",
        type=positive_int,
        default=None,
        help="at most this many episodes, round-robin over the houses (default: all)",
    )
    parser.add_argument(
        "--stratify",
        action="store_true",
        help="an equal number of episodes per start-to-goal distance bin (< 5 m, 5-10 m, >= 10 m): "
        "--max-episodes / 3 each, or as many as the smallest bin holds",
    )
    parser.add_argument("--max-steps", type=positive_int, default=None, help="default: the preset's (500)")
    parser.add_argument("--batch", type=positive_int, default=8, help="environments per rollout")
    parser.add_argument("--max-nodes", type=positive_int, default=OVGSpec.max_nodes, help="OVG padding size (nodes)")
    parser.add_argument(
        "--decide-share",
        type=unit_interval,
        default=DECIDE_SHARE,
        help="decision slots as a share of the batch: the panorama, OVG update and values run only for the "
        "environments deciding at a step, at most this share (others wait a step, counted); 0: every "
        "environment every step",
    )
    parser.add_argument(
        "--front-candidates-only",
        action="store_true",
        help="candidates only ahead (-30/0/+30 deg), not also in open panorama directions",
    )
    parser.add_argument("--small-cameras", action="store_true", help="64x48 front, 16x24 panorama views")
    parser.add_argument("--renderer", type=renderer, default="jax", help=RENDERER_HELP)
    parser.add_argument(
        "--detector",
        default="realistic",
        choices=sorted(DETECTORS),
        help="the goal detector: realistic (5 m range, 3 detections of one place, per-frame misses and false "
        "positives) or perfect (every goal pixel within 3 m, nothing else: the upper bound)",
    )
    parser.add_argument(
        "--detector-miss", type=float, default=None, help="per-frame miss rate (default: the detector's)"
    )
    parser.add_argument(
        "--detector-fp", type=float, default=None, help="per-frame false-positive rate (default: the detector's)"
    )
    parser.add_argument(
        "--success",
        default=EPISODE.success_rule,
        choices=SUCCESS_RULES,
        help="success region: view-points (stop within 1 m of the goal where it is in view, as ObjectNav) or "
        "distance (anywhere navigable within 1 m of it); the episodes stay the same",
    )
    parser.add_argument("--record", type=count, default=0, help="write a rerun recording of the first N episodes")
    parser.add_argument("--record-agents", default=None, help="comma-separated agents to record (default: all)")
    parser.add_argument("--out", default=None, help="default results/eval/<preset>")
    parser.add_argument(
        "--seed", type=seed_int, default=0, help="random seed of the rollouts (noise, detector, random subgoals)"
    )
    return parser


def incomplete(expected: list[str], summaries: dict, n: int) -> dict[str, int]:
    """{agent: episodes done} of every expected agent that has not finished
    all ``n`` episodes, those whose program has not started among them (0)."""
    done = {k: v["overall"]["episodes"] for k, v in summaries.items()}
    return {k: done.get(k, 0) for k in expected if done.get(k, 0) < n}


def sr_by_distance_png(path: Path, summaries: dict, title: str) -> Path:
    """A PNG of each agent's SR by start-to-goal distance bin, with its 95% half-width."""
    from ovgjax.viz.charts import grouped_bars

    bins = [label for _, _, label in EPISODE.distance_bins]
    names = list(summaries)
    sr = np.full((len(names), len(bins)), np.nan)
    ci = np.full_like(sr, np.nan)
    for i, name in enumerate(names):
        for j, b in enumerate(bins):
            cell = summaries[name].get("per_distance", {}).get(b)
            if cell and cell["episodes"]:
                sr[i, j], ci[i, j] = 100 * cell["sr"][0], 100 * cell["sr"][1]
    labels = [f"{b} ({summaries[names[0]].get('per_distance', {}).get(b, {}).get('episodes', 0)})" for b in bins]
    return grouped_bars(path, title, labels, names, sr, ci)


def _detector_text(d) -> str:
    return (
        f"range {d.max_range_m:g} m, {d.confirmations} detection{'s' if d.confirmations > 1 else ''} of a place, "
        f"miss {d.miss_rate:g}, false positive {d.false_positive_rate:g} per frame"
    )


def _checked_args(parser: argparse.ArgumentParser, argv: list[str]):
    """(args, agents, settings, models): the flags, each agent and model found
    and read in full before anything is built or compiled; exits 2 naming
    what is wrong."""
    args = parser.parse_args(argv)
    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    if not agents and not args.variant:
        parser.error(f"--agents {args.agents!r} names no agent; choose from {', '.join(AGENTS)}")
    bad = [a for a in agents if a not in AGENTS]
    if bad:
        parser.error(f"unknown agent(s) {bad}; choose from {', '.join(AGENTS)}")
    try:
        variants = parse_variants(args.variant, agents)
    except ValueError as err:
        parser.error(str(err))
    agents += list(variants)
    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    if not settings or any(s not in ("clean", "noisy") for s in settings):
        parser.error(f"--settings takes clean and/or noisy, got {args.settings!r}")
    if args.record_agents is not None:
        named = [a.strip() for a in args.record_agents.split(",") if a.strip()]
        stray = [a for a in named if a not in agents]
        if not named or stray:
            parser.error(
                f"--record-agents {args.record_agents!r}: record only agents of --agents ({', '.join(agents)})"
            )
    fail_unwritable(parser, "--out", args.out or f"results/eval/{args.preset}")
    models = {
        "ovgnav": args.model,
        "commonsense-only": args.model_commonsense_only,
        "visual-only": args.model_visual_only,
        **variants,
    }
    for agent in agents:  # every model is found before anything is built or compiled
        for folder in model_folders(models, agent):
            if agent in NO_MODEL:
                continue
            flag = {
                "ovgnav": "--model",
                "commonsense-only": "--model-commonsense-only",
                "visual-only": "--model-visual-only",
            }.get(agent, f"--variant {agent}=...")
            if folder is None:
                parser.error(f"agent {agent!r} needs a trained model: pass {flag} (ovgjax train --out)")
            if not (Path(folder) / "model.json").is_file():
                parser.error(
                    f"agent {agent!r}: {Path(folder) / 'model.json'} is missing (train a model with "
                    f"`ovgjax train --out {folder}` first, or pass another folder with {flag})"
                )
            try:  # read in full, so a damaged file is named before anything is built
                load_model(folder)
            except ValueError as err:
                parser.error(f"agent {agent!r}: {err}")
    overrides = {"miss_rate": args.detector_miss, "false_positive_rate": args.detector_fp}
    try:
        args.detector_spec = dataclasses.replace(
            DETECTORS[args.detector], **{k: v for k, v in overrides.items() if v is not None}
        )
    except ValueError as err:
        parser.error(f"--detector-miss / --detector-fp: {err}")
    return args, agents, settings, models


def _episodes(parser: argparse.ArgumentParser, args, generated=None):
    """(preset, episodes, prepared houses, max steps) of the preset's split
    (``generated``: its episodes, houses and preset, already made) or of
    ``--episodes FILE``, checked against their houses."""
    preset = PRESETS[args.preset] if generated is None else generated[2]
    max_steps = args.max_steps or preset.max_steps
    if args.episodes is None and generated is not None:
        episodes, houses, _ = generated
    elif args.episodes is None:
        episodes, houses, _ = generate_split(preset, args.split)
    else:
        try:
            episodes, house_config, doc = load_episodes(args.episodes, preset.house)
            preset = dataclasses.replace(preset, house=house_config)  # the prior oracle's training houses too
            houses = prepare_houses([e.house_seed for e in episodes], house_config)
            check_in_houses(episodes, houses, args.episodes, trust_file=args.trust_file)
        except ValueError as err:
            parser.error(str(err))
        max_steps = args.max_steps or int(doc.get("max_steps", preset.max_steps))
    try:
        episodes, houses = under_success_rule(episodes, houses, args.success)
    except ValueError as err:
        parser.error(f"--success {args.success}: {err}")
    if args.stratify:
        try:
            episodes = stratify(episodes, args.max_episodes)
        except ValueError as err:
            parser.error(f"--stratify: {err}")
    elif args.max_episodes is not None:
        episodes = interleave(episodes)[: args.max_episodes]  # spread over every house
    return preset, episodes, houses, max_steps


def evaluate_command(argv: list[str], generated=None) -> dict:
    """``ovgjax eval``: check the flags and models, pick the episodes, run each
    setting's agent programs, and write the report after every batch.
    ``generated``: (episodes, houses, preset) of a split the caller has made
    already (``ovgjax bench world``, whose preset may vary a named one)."""
    from ovgjax.sim.env import sim_config

    parser = _parser()
    args, agents, settings, models = _checked_args(parser, argv)
    recorded = agents if args.record_agents is None else [a.strip() for a in args.record_agents.split(",")]
    preset, episodes, houses, max_steps = _episodes(parser, args, generated)
    # The rollout keeps a few numbers per step and environment (actions, poses, decisions): about 64 bytes.
    fits_memory(parser, f"--max-steps {max_steps} at --batch {args.batch}", max_steps * args.batch * 64.0)
    cfg = fit_boxes(sim_config(args.small_cameras, args.renderer), episodes, houses)
    table = text_table()
    spec = OVGSpec(max_nodes=args.max_nodes, feat_dim=table.dim, panorama_candidates=not args.front_candidates_only)
    out = claim_out(parser, args.out or f"results/eval/{preset.name}")
    summaries, timings = {}, {}
    shape = field_shape(episodes, houses)
    n = len(episodes)
    # The room-level bounds know each house's rooms and the training houses' prior, never the field.
    rooms = RoomKnowledge(houses, training_prior(preset)) if set(agents) & set(ROOM_AGENTS) else None
    # Every program's agents by the name they report under: one not yet run is incomplete too.
    expected = [a if len(settings) == 1 else f"{a} ({st})" for st in settings for g in agent_groups(agents) for a in g]

    def write_report(final: bool = True) -> dict:
        # Written after every batch, so a run cut short keeps what it measured.
        pairs = paired_comparisons(summaries)  # once for the report and the JSON (bootstraps are not free)
        report = markdown_report(summaries, tuple(settings), pairs)
        so_far = incomplete(expected, summaries, n)
        header = (
            f"{args.episodes or f'{args.preset} {args.split}'}: {len(episodes)} episodes, max {max_steps} steps, "
            f"{cfg.camera.width}x{cfg.camera.height} camera, success at {args.success}, {args.detector} detector "
            f"({_detector_text(args.detector_spec)}); "
            "SR/SPL in %, ± the 95% confidence half-width\n\n"
        )
        if args.episodes and args.trust_file:
            header += (
                "The episode file's distances, goals and view points were taken as they are (--trust-file), "
                "not checked against the regenerated houses: SPL divides by the file's distances.\n\n"
            )
        if so_far:
            done = "; ".join(f"{k}: the first {v} of {n} episodes" for k, v in so_far.items())
            header += (
                f"Incomplete (still running or cut short): {done} (the same episodes for every agent of a program).\n\n"
            )
        if final:
            print(header + report)
        write_atomic(out / "report.md", header + report + "\n")
        if summaries:
            sr_by_distance_png(out / "sr_by_distance.png", summaries, f"{args.episodes or args.preset}: SR by distance")
        doc = {
            "preset": args.preset,
            "split": args.split,
            "episodes": [e.episode_id for e in episodes],
            "max_steps": max_steps,
            "settings": settings,
            "agents": agents,
            "summaries": summaries,
            "paired": pairs,
            "timings": timings,
            "incomplete": so_far,
            "detector": dataclasses.asdict(args.detector_spec),
            "success_rule": args.success,
            "args": {k: v for k, v in vars(args).items() if k != "detector_spec"},
        }
        write_json(out / "eval.json", doc)
        return doc

    def keep_agents(res: dict[str, np.ndarray], names: list[str], group: list[str], done: int) -> None:
        for name, agent, own in zip(names, group, per_agent(res, len(names), done)):
            summaries[name] = summarise(own)
            folders = model_folders(models, agent)
            if len(folders) > 1:  # each training seed's own episodes, for the spread
                summaries[name]["per_model"] = [
                    {"model": f, **summarise({k: v[j :: len(folders)] for k, v in own.items()})["overall"]}
                    for j, f in enumerate(folders)
                    if j < len(own["called_stop"])
                ]

    for setting in settings:
        noise = 1.0 if setting == "noisy" else 0.0
        for group in agent_groups(agents):
            names = [a if len(settings) == 1 else f"{a} ({setting})" for a in group]

            def each_batch(res, names=names, group=group):
                done = len(res["called_stop"]) // len(names)
                if 0 < done < n:
                    keep_agents(res, names, group, done)
                    write_report(final=False)

            res, timing = _run_program(
                group,
                names,
                setting,
                episodes,
                houses,
                cfg,
                table,
                spec,
                models,
                max_steps,
                args,
                shape,
                each_batch,
                rooms,
            )
            keep_agents(res, names, group, n)
            for agent, name in zip(group, names):
                timings[name] = timing
                if args.record and agent != "frontier" and agent in recorded:
                    one = make_agents([agent], cfg, table, spec, models, args.detector_spec, rooms)
                    written = record(
                        episodes[: args.record],
                        houses,
                        cfg,
                        *one,
                        max_steps,
                        noise,
                        args.seed,
                        setting,
                        out / "recordings",
                        f"{agent}-{setting}",
                        args.odometry,
                    )
                    print("  wrote " + ", ".join(str(p) for p in written))
            write_report(final=False)
    return write_report()


def _run_program(
    group, names, setting, episodes, houses, cfg, table, spec, models, max_steps, args, shape, each_batch, rooms=None
):
    """One compiled program: every agent of ``group`` on every episode in one
    setting (the noisy one with visual odometry), episode by episode;
    ``each_batch`` sees the results so far. Returns (results, timing)."""
    noise = 1.0 if setting == "noisy" else 0.0
    estimator, vo_stats = None, None
    if setting == "noisy":
        estimator, vo_stats = make_odometry(args.odometry, cfg.camera)
    make_policy, make_inputs = make_agents(group, cfg, table, spec, models, args.detector_spec, rooms)
    jobs = [e for e in episodes for _ in group]
    bar = Progress(len(jobs), ", ".join(names))
    t0 = time.perf_counter()
    batch = min(args.batch, len(jobs))  # no padding beyond one batch
    res = run_episodes(
        jobs,
        houses,
        cfg,
        make_policy,
        make_inputs,
        max_steps,
        batch,
        noise=noise,
        seed=args.seed,
        pose_estimator=estimator,
        keep=None if group == ["frontier"] else keep_ovg_agent,
        progress=lambda d, t: bar.update(d),
        shape=shape,
        each_batch=each_batch,
        decide_share=args.decide_share or None,
    )
    bar.close()
    dt = time.perf_counter() - t0
    waits = float(res["waits"].sum())
    steps = float(agent_steps(res["stop_step"], res["waits"], max_steps).sum())
    timing = {
        "seconds": dt,
        "env_steps": steps,
        "env_steps_per_s": steps / dt,
        "batch": batch,
        "program": names,
        "decide_share": args.decide_share,
        "renderer": args.renderer,
        "waits": waits,
        "episodes_that_waited": int((res["waits"] > 0).sum()),
    }
    if vo_stats is not None:
        timing["visual_odometry"] = dict(vo_stats)
        print(
            f"  visual odometry ({args.odometry}): {vo_stats['seconds']:.1f} s of {dt:.1f} s on the host, "
            f"{vo_stats['frames']} frame pairs, {vo_stats['fallbacks']} fell back to the action"
        )
    elif "odometry_moves" in res:
        moves, fell = int(res["odometry_moves"].sum()), int(res["odometry_fallbacks"].sum())
        timing["visual_odometry"] = {"kind": args.odometry, "frames": moves, "fallbacks": fell}
        print(f"  {args.odometry} odometry on the device: {moves} frame pairs, {fell} fell back to the action")
    print(f"  {steps:.0f} env-steps in {dt:.1f} s ({steps / dt:.1f}/s, compile included), batch {batch}", flush=True)
    if args.decide_share:
        print(
            f"  decision slots {args.decide_share:g} of the batch: {timing['episodes_that_waited']} of "
            f"{len(jobs)} episodes waited, {waits:.0f} steps in all ({waits / max(steps + waits, 1):.2%} of the steps)"
        )
    return res, timing


def record(
    episodes,
    houses,
    cfg,
    make_policy,
    make_inputs,
    max_steps: int,
    noise: float,
    seed: int,
    setting: str,
    folder: Path,
    name: str,
    odometry: str = "depth",
) -> list[Path]:
    """The recorded configuration of the rollout: the same episodes (and
    seed) again, alone in their batch, keeping every step's images and
    decisions (an agent's random draws may differ from its scored run's)."""
    from ovgjax.viz.episode import keep_recording, nav_trace, record_episodes

    estimator = make_odometry(odometry, cfg.camera)[0] if setting == "noisy" else None
    res = run_episodes(
        episodes,
        houses,
        cfg,
        make_policy,
        make_inputs,
        max_steps,
        len(episodes),
        noise=noise,
        seed=seed,
        pose_estimator=estimator,
        keep=keep_recording,
        trace=nav_trace,
    )
    return record_episodes(folder, episodes, houses, res, name)
