"""``ovgjax generate ovgs``: OVGs grown by a mix of policies, stored as shards."""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import time
import uuid
from pathlib import Path

from ovgjax.benchmark import abstract_nbytes
from ovgjax.checks import (
    RENDERER_HELP,
    claim_out,
    fail_unwritable,
    fits_memory,
    input_error,
    positive_float,
    positive_int,
    renderer,
    seed_int,
    unit_interval,
)
from ovgjax.config import DECIDE_SHARE, PAPER_DATASET
from ovgjax.dataset.collect import POLICIES, assign_policies, fitted_collector, label_stats, parse_mix, step_budget
from ovgjax.dataset.snapshots import concat, nbytes
from ovgjax.dataset.storage import check_append, publish_splits, save_store
from ovgjax.files import write_json
from ovgjax.ovg.graph import OVGSpec, init
from ovgjax.perception.features import SceneEncoderSpec
from ovgjax.perception.text import text_table
from ovgjax.progress import Progress
from ovgjax.rollout import fit_boxes
from ovgjax.scene.episodes import PRESETS, generate_split, house_seeds, interleave
from ovgjax.sim.env import sim_config


def generate_ovgs(argv: list[str]) -> dict:
    parser = argparse.ArgumentParser(
        prog="ovgjax generate ovgs",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Collect OVGs with a mix of policies and store them as shards.",
    )
    parser.add_argument(
        "--preset", default="tiny", choices=sorted(PRESETS), help="episode preset whose houses are collected in"
    )
    parser.add_argument("--out", default=None, help="folder (default results/ovgs/<preset>)")
    parser.add_argument(
        "--policy",
        default="oracle",
        help="collecting policies and their shares of the episodes, e.g. oracle:0.5,ovgnav:0.5 "
        f"(of {', '.join(POLICIES)}; random = OVG-Nav with random subgoals)",
    )
    parser.add_argument("--model", default=None, help="OVGNet folder for the ovgnav policy (ovgjax train --out)")
    parser.add_argument(
        "--append",
        action="store_true",
        help="add to the store in --out (a new round, e.g. with the latest model) instead of replacing it",
    )
    parser.add_argument("--batch", type=positive_int, default=16, help="episodes per rollout batch")
    parser.add_argument(
        "--max-episodes",
        type=positive_int,
        default=None,
        help="collect at most this many episodes per split (and project the full time)",
    )
    parser.add_argument(
        "--max-val-episodes",
        type=positive_int,
        default=None,
        help="at most this many validation episodes (default: --max-episodes)",
    )
    parser.add_argument(
        "--max-steps",
        type=positive_int,
        default=None,
        help="step budget of the exploring policies (default: the preset's episode limit; the "
        "oracle's covers its longest path)",
    )
    parser.add_argument(
        "--time-budget",
        type=positive_float,
        default=None,
        help="seconds of collection in all, shared by the splits in proportion to their "
        "episodes; each stops after the batch that overruns its share",
    )
    parser.add_argument("--small-cameras", action="store_true", help="64x48 front, 16x24 panorama views")
    parser.add_argument("--renderer", type=renderer, default="jax", help=RENDERER_HELP)
    parser.add_argument("--max-nodes", type=positive_int, default=OVGSpec.max_nodes, help="OVG padding size (nodes)")
    parser.add_argument(
        "--front-candidates-only",
        action="store_true",
        help="candidates only ahead (-30/0/+30 deg), not also in open panorama directions",
    )
    parser.add_argument(
        "--decide-share",
        type=unit_interval,
        default=DECIDE_SHARE,
        help="decision slots of the exploring policies as a share of the batch (as in ovgjax eval; 0: every "
        "environment every step)",
    )
    parser.add_argument("--seed", type=seed_int, default=0, help="seed of the rollouts and the policy assignment")
    args = parser.parse_args(argv)
    try:
        mix = parse_mix(args.policy)
    except ValueError as err:
        parser.error(str(err))
    value_fn = None
    table = text_table()
    if "ovgnav" in mix:
        if args.model is None:
            parser.error("--policy ovgnav needs --model (a folder written by ovgjax train)")
        from ovgjax.model.io import load_model
        from ovgjax.nav.values import ovgnet_values
        from ovgjax.perception.features import goal_tables

        try:
            params, model_cfg = load_model(args.model)
        except (ValueError, OSError) as err:
            parser.error(f"--model: {err}")
        value_fn = ovgnet_values(params, model_cfg, goal_tables(table))
    spec = OVGSpec(max_nodes=args.max_nodes, feat_dim=table.dim, panorama_candidates=not args.front_candidates_only)
    # Each episode of a batch carries its OVG through the rollout: a lower bound, judged before anything is written.
    per_ovg = abstract_nbytes(lambda: init(spec))
    fits_memory(
        parser,
        f"--batch {args.batch} at --max-nodes {args.max_nodes}",
        args.batch * per_ovg,
        "lower --batch (under {fits}) or --max-nodes",
        unit_bytes=per_ovg,
    )
    preset = PRESETS[args.preset]
    out = Path(args.out or f"results/ovgs/{preset.name}")
    fail_unwritable(parser, "--out", out)
    claim_out(parser, out)
    # A new store is collected here and replaces out/train and out/val only when both are whole;
    # one left by a run that was stopped is removed (this process holds the folder).
    staging = out / ".staging"
    shutil.rmtree(staging, ignore_errors=True)
    t0 = time.perf_counter()
    splits = {}
    for split in ("train", "val"):
        bar = Progress(len(house_seeds(preset, split)), f"{split} houses", waiting="generating")
        episodes, houses, _ = generate_split(preset, split, progress=lambda d, t, m: bar.update(d))
        bar.close()
        splits[split] = (interleave(episodes), houses)
    print(f"houses and episodes in {time.perf_counter() - t0:.0f} s", flush=True)
    # One simulator, step budget and field shape for both splits: one compile a policy.
    every = [e for eps, _ in splits.values() for e in eps]
    every_house = {s: h for _, houses in splits.values() for s, h in houses.items()}
    caps = {
        "train": args.max_episodes,
        "val": args.max_episodes if args.max_val_episodes is None else args.max_val_episodes,
    }
    chosen = {k: eps[: caps[k]] for k, (eps, _) in splits.items()}
    cfg = fit_boxes(sim_config(args.small_cameras, args.renderer), every, every_house)
    oracle_steps = step_budget([e for eps in chosen.values() for e in eps], preset.max_steps)
    explore_steps = args.max_steps or preset.max_steps
    collectors = {
        name: fitted_collector(
            every,
            every_house,
            table,
            cfg,
            spec,
            oracle_steps if name == "oracle" else explore_steps,
            args.batch,
            seed=args.seed,
            policy=name,
            value_fn=value_fn,
            decide_share=args.decide_share or None,
        )
        for name in mix
    }

    collection = uuid.uuid4().hex[:12]  # one id for both splits of this run (train checks it)

    def store_config(split: str) -> dict:
        return {
            "preset": preset.name,
            "split": split,
            "collection": collection,
            "sim": repr(cfg),
            "ovg": dataclasses.asdict(spec),
            "text_table_dim": table.dim,
            "encoder": {"name": "scene", **dataclasses.asdict(SceneEncoderSpec())},
            "policies": list(POLICIES),
        }

    if args.append:  # refuse before anything compiles
        for split in splits:
            if (out / split / "manifest.json").is_file():
                try:
                    check_append(out / split, store_config(split))
                except ValueError as err:
                    raise input_error(f"ovgjax generate ovgs: {err}") from err
    report = {
        "preset": preset.name,
        "small_cameras": args.small_cameras,
        "renderer": args.renderer,
        "batch": args.batch,
        "policy": mix,
        "model": args.model,
        "rollout_steps": {"oracle": oracle_steps, "explore": explore_steps},
        "time_budget_s": args.time_budget,
        "splits": {},
    }
    for split, (episodes, houses) in splits.items():
        total = len(episodes)
        share = None if args.time_budget is None else args.time_budget * total / len(every)
        owner = assign_policies(len(chosen[split]), mix, args.seed)
        stores, done, counts, by_policy = [], 0, {}, {}
        t0 = time.perf_counter()
        for name in mix:
            mine = [e for e, o in zip(chosen[split], owner) if POLICIES[o] == name]
            if not mine:
                continue
            bar = Progress(len(mine), f"{split} episodes, {name}")
            t1 = time.perf_counter()
            budget = None if share is None else t1 + share * mix[name]
            store, n_done, c = collectors[name](mine, houses, progress=lambda d, t: bar.update(d), deadline=budget)
            bar.close()
            stores.append(store)
            done += n_done
            by_policy[name] = {
                "episodes": n_done,
                "snapshots": int(store.snapshots.shape[0]),
                "snapshots_per_episode": store.snapshots.shape[0] / max(n_done, 1),
                "seconds": time.perf_counter() - t1,
                "env_steps_per_s": c["env_steps"] / max(time.perf_counter() - t1, 1e-9),
                **c,
            }
            for key, value in c.items():
                counts[key] = counts.get(key, 0) + value
        dt = time.perf_counter() - t0
        store = concat(stores)
        config = {
            **store_config(split),
            "rounds": [
                {
                    "policy": mix,
                    "model": args.model,
                    "seed": args.seed,
                    "episodes": done,
                    "snapshots": int(store.snapshots.shape[0]),
                    "rollout_steps": report["rollout_steps"],
                }
            ],
        }
        try:
            manifest = save_store((out if args.append else staging) / split, [store], config, append=args.append)
        except ValueError as err:
            raise SystemExit(f"ovgjax generate ovgs: {err}") from err
        n = int(store.snapshots.shape[0])
        rate = n / dt
        per_episode = n / max(done, 1)
        stats = {
            "episodes": done,
            "episodes_in_split": total,
            "houses": len({e.house_seed for e in episodes[:done]}),
            "snapshots": n,
            "snapshots_per_episode": per_episode,
            "store_snapshots": manifest["snapshots"],
            "by_policy": by_policy,
            "labels": label_stats(store),
            **counts,
            "bytes_on_disk": manifest["bytes_on_disk"],
            "bytes_per_snapshot": manifest["bytes_per_snapshot"],
            "bytes_per_snapshot_in_memory": nbytes(store) / max(n, 1),
            "naive_bytes_per_snapshot": manifest["naive_bytes_per_snapshot"],
            "seconds": dt,
            "snapshots_per_s": rate,
            "episodes_per_s": done / dt,
            "env_steps_per_s": counts.get("env_steps", 0) / dt,
            "projected_seconds_for_split": dt * total / max(done, 1),
            # The first batch carries the compile, so these projections are upper bounds.
            "projected_seconds_for_paper_snapshots": PAPER_DATASET.num_snapshots / max(rate, 1e-9),
        }
        report["splits"][split] = stats
        lab = stats["labels"]
        print(
            f"{split}: {done}/{total} episodes ({stats['houses']} houses) -> {n} snapshots "
            f"({per_episode:.1f}/episode; "
            + ", ".join(f"{k} {v['snapshots']}" for k, v in by_policy.items())
            + f") in {dt:.0f} s ({rate:.1f}/s, {stats['env_steps_per_s']:.0f} env-steps/s, compile included); "
            f"{counts.get('dropped', 0)} snapshots dropped after a full "
            f"history log, {counts.get('node_overflow', 0)} graphs full; labels: "
            f"{100 * lab['fallback_share']:.1f}% of nodes fell back to 0, |dv| over edges p50 "
            f"{lab['abs_dv_p50']:.3f} p99 {lab['abs_dv_p99']:.3f}; "
            f"{stats['bytes_on_disk'] / 2**20:.2f} MiB on disk, {stats['bytes_per_snapshot']:.0f} B/snapshot "
            f"vs {stats['naive_bytes_per_snapshot']} B naive; projected: whole split "
            f"{stats['projected_seconds_for_split'] / 60:.1f} min, {PAPER_DATASET.num_snapshots:,} snapshots "
            f"{stats['projected_seconds_for_paper_snapshots'] / 60:.1f} min",
            flush=True,
        )
        if args.append:
            write_json(out / "report.json", report)
    if not args.append:  # both splits are whole: now they replace the store that was there
        publish_splits(staging, out, list(splits))
        write_json(out / "report.json", report)
    return report
