"""``ovgjax bench signal``: how well each cue alone ranks the directions towards the goal.

The direction-ranking probe of ``ovgjax.eval.signal``: for random (pose,
goal) pairs in a preset's training and validation houses, the 12 panorama
directions are ranked by each cue (psi in both forms, the goal text's
cosine with the view, goal pixels in view, the most open direction, a
trained OVGNet's first-decision values, random) and scored against the true
object value 1-3 m out (NRS, Spearman; intervals resample the houses). Each
encoder of ``--encoders`` sees the same pairs and views. A second table is
the linear probe from a view's feature to the room type it shows, fitted on
the training houses' views and scored on the validation houses'.

    ovgjax bench signal [--preset mp3d-like] [--pairs 40] [--model RUN]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.bench import bench_parser, finish
from ovgjax.benchmark import machine_info, markdown_table
from ovgjax.checks import fail_unwritable, positive_int, seed_int
from ovgjax.eval import signal as sg
from ovgjax.perception import ENCODERS, goal_tables, make_encoder, text_table
from ovgjax.progress import Progress
from ovgjax.scene import PRESETS, house_seeds
from ovgjax.scene.episodes import prepare_house
from ovgjax.sim.env import sim_config

SPLITS = ("train", "val")


def _encoders(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in ENCODERS]
    if not names or bad:
        raise argparse.ArgumentTypeError(f"choose from {', '.join(ENCODERS)}, got {text!r}")
    return list(dict.fromkeys(names))


def _probe_house(seed, preset, cfg, encoders, goals, model, n_pairs: int, draw_seed: int, rooms: dict) -> list[dict]:
    """One house's (pose, goal) pairs, each with every cue's NRS and Spearman
    correlation against the true direction values; appends the views'
    features and room types to ``rooms[encoder]``."""
    prep = prepare_house(seed, preset.house)
    rng = np.random.default_rng(np.random.SeedSequence([draw_seed, seed, 0x516]))
    pairs = sg.sample_pairs(prep, n_pairs, rng)
    if len(pairs) == 0:
        return []
    dv = sg.direction_values(prep, pairs)
    views = sg.render_pairs(prep, pairs, cfg.panorama_view, cfg.max_boxes, cfg.render_candidates)
    goal = jnp.asarray(pairs[:, 3].astype(np.int32))
    shown = sg.view_room(views)
    tie = rng.random(dv.value.shape) * 1e-6  # random tie-breaking among equal scores
    base = {"open": dv.free_m + tie, "random": rng.random(dv.value.shape)}
    per_pair = [
        {"house": seed, "goal": int(g), "free": int(dv.valid[i].sum()), "nrs": {}, "spearman": {}}
        for i, g in enumerate(pairs[:, 3])
    ]
    for e, (name, enc) in enumerate(encoders.items()):
        key = jax.random.fold_in(jax.random.key(draw_seed), seed)
        feats = sg.encode_views(enc, views, key)
        f_np = np.asarray(feats)
        rooms[name][0].append(f_np.reshape(-1, f_np.shape[-1]))
        rooms[name][1].append(shown.reshape(-1))
        cues = {k: np.asarray(v) for k, v in sg.feature_cues(feats, views, goal, goals).items()}
        if model is not None and e == 0:
            cues["model"] = np.asarray(sg.model_cue(*model, goals, feats, jnp.asarray(dv.valid), goal))
        cues["goal-pixels"] = cues["goal-pixels"] + tie
        if e == 0:
            cues.update(base)
        for i, r in enumerate(per_pair):
            r["random_nrs"] = sg.random_pair_nrs(dv.value[i], dv.valid[i])
            for cue, s in cues.items():
                label = cue if cue in base or cue == "model" else f"{cue} [{name}]"
                r["nrs"][label] = sg.pair_nrs(s[i], dv.value[i], dv.valid[i])
                r["spearman"][label] = sg.pair_spearman(s[i], dv.value[i], dv.valid[i])
    return per_pair


def _cue_results(rows: dict) -> tuple[list, dict]:
    """Per split and cue: NRS against random with house-clustered intervals (table rows, results)."""
    table_rows, results = [], {}
    for split in SPLITS:
        rs = [r for r in rows[split] if r["free"] > 0]
        if not rs:
            continue
        house = np.array([r["house"] for r in rs])
        rand = np.array([r["random_nrs"] for r in rs])
        cues = list(rs[0]["nrs"])
        results[split] = {"pairs": len(rs), "houses": len(set(house.tolist())), "random_nrs": float(rand.mean())}
        for cue in cues:
            nrs = np.array([r["nrs"][cue] for r in rs])
            rho = np.array([r["spearman"][cue] for r in rs])
            m, lo, hi = sg.cluster_ci(nrs - rand, house)
            sm, slo, shi = sg.cluster_ci(rho, house)
            results[split][cue] = {
                "nrs": float(np.nanmean(nrs)),
                "nrs_minus_random": [m, lo, hi],
                "spearman": [sm, slo, shi],
                "spearman_pairs": int(np.isfinite(rho).sum()),
            }
            table_rows.append(
                [
                    split,
                    cue,
                    len(rs),
                    f"{np.nanmean(nrs):.3f}",
                    f"{rand.mean():.3f}",
                    f"{m:+.3f} [{lo:+.3f}, {hi:+.3f}]",
                    f"{sm:+.3f} [{slo:+.3f}, {shi:+.3f}]",
                ]
            )
    return table_rows, results


def _room_probes(rooms: dict, encoders) -> tuple[list, dict]:
    """Per encoder: a linear probe of the room type a view shows, fitted on training houses (table rows, results)."""
    probe_rows, probes = [], {}
    for name in encoders:
        (tx, ty), (vx, vy) = (
            [np.concatenate(part) if part else np.zeros((0,)) for part in rooms[s, name]] for s in SPLITS
        )
        if len(tx) and len(vx):
            p = sg.linear_room_probe(tx, ty, vx, vy)
            probes[name] = p
            probe_rows.append(
                [
                    name,
                    p["train_views"],
                    p["test_views"],
                    f"{p['accuracy']:.3f}",
                    f"{p['majority']:.3f}",
                    f"{p['chance']:.3f}",
                ]
            )
    return probe_rows, probes


def _probe_houses(args, seeds: dict, preset, cfg, encoders: dict, goals, model) -> tuple[dict, dict]:
    """Every probed house's (pose, goal) pairs: ({split: one dict a pair},
    {(split, encoder): (features, room types) a view})."""
    rows = {s: [] for s in SPLITS}  # one dict per pair
    rooms = {(s, e): ([], []) for s in SPLITS for e in encoders}  # (features, room types) per view
    bar = Progress(sum(len(v) for v in seeds.values()), "probe houses", waiting="generating and compiling")
    done = 0
    for split in SPLITS:
        for seed in seeds[split]:
            per_pair = _probe_house(
                seed, preset, cfg, encoders, goals, model, args.pairs, args.seed, {e: rooms[split, e] for e in encoders}
            )
            if not per_pair:
                continue
            rows[split] += per_pair
            done += 1
            bar.update(done, f"{split} house {seed}: {len(per_pair)} pairs")
    bar.close()
    return rows, rooms


def main(argv: list[str] | None = None) -> dict:
    parser = bench_parser("signal", __doc__, "results/bench/signal.json")
    parser.add_argument("--preset", default="mp3d-like", choices=sorted(PRESETS), help="whose houses")
    parser.add_argument("--pairs", type=positive_int, default=40, help="(pose, goal) pairs per house")
    parser.add_argument("--train-houses", type=positive_int, default=11, help="training houses probed (the first ones)")
    parser.add_argument("--val-houses", type=positive_int, default=None, help="validation houses probed (default all)")
    parser.add_argument("--encoders", type=_encoders, default=["scene", "area-mean"], help="comma-separated")
    parser.add_argument("--model", default=None, help="a trained OVGNet folder: adds the model cue (first encoder)")
    parser.add_argument("--full-cameras", action="store_true", help="the full 32x48 panorama views (default 16x24)")
    parser.add_argument("--seed", type=seed_int, default=0, help="pair draws and encoder noise")
    args = parser.parse_args(argv)
    fail_unwritable(parser, "--out", Path(args.out), folder=False)
    model = None
    if args.model:
        from ovgjax.model.io import load_model

        try:
            model = load_model(args.model)
        except ValueError as err:
            parser.exit(2, f"ovgjax bench signal: {err}\n")
    preset = PRESETS[args.preset]
    table = text_table()
    goals = goal_tables(table)
    cfg = sim_config(small=not args.full_cameras)
    encoders = {name: make_encoder(table, name) for name in args.encoders}
    seeds = {
        "train": house_seeds(preset, "train")[: args.train_houses],
        "val": house_seeds(preset, "val")[: args.val_houses],
    }
    t0 = time.perf_counter()
    rows, rooms = _probe_houses(args, seeds, preset, cfg, encoders, goals, model)
    elapsed = time.perf_counter() - t0
    table_rows, results = _cue_results(rows)
    print(
        markdown_table(["houses", "cue", "pairs", "NRS", "random", "NRS - random [95%]", "Spearman [95%]"], table_rows)
    )
    probe_rows, probes = _room_probes(rooms, encoders)
    if probe_rows:
        print()
        print("room type a view shows, linear probe (fitted on training houses, scored on validation houses):")
        print(
            markdown_table(["encoder", "train views", "val views", "accuracy", "majority type", "chance"], probe_rows)
        )
    print(f"{sum(len(r) for r in rows.values())} pairs in {elapsed:.0f} s")
    doc = {
        "benchmark": "signal",
        "preset": args.preset,
        "pairs_per_house": args.pairs,
        "encoders": args.encoders,
        "model": args.model,
        "cameras": "full" if args.full_cameras else "small",
        "seed": args.seed,
        "results": results,
        "room_probe": probes,
        "elapsed_s": elapsed,
        "machine": machine_info(),
    }
    finish(args.out, doc)
    return doc


if __name__ == "__main__":
    main()
