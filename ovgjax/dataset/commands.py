"""``ovgjax generate ovgs``: OVGs along shortest paths, stored as shards."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path

from ovgjax.config import ACTIONS
from ovgjax.dataset.collect import fit_boxes, fitted_collector
from ovgjax.dataset.snapshots import nbytes
from ovgjax.dataset.storage import save_store
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.text import text_table
from ovgjax.progress import Progress
from ovgjax.scene.episodes import PRESETS, generate_split, house_seeds, interleave
from ovgjax.sim.env import SimConfig
from ovgjax.sim.render import CameraSpec


def sim_config(small: bool) -> SimConfig:
    """The simulator of collection; ``small`` shrinks the cameras (CPU runs)."""
    if not small:
        return SimConfig()
    return SimConfig(camera=CameraSpec(width=64, height=48),
                     panorama_view=CameraSpec(width=16, height=24, hfov_deg=30.0))


def step_budget(episodes, cap: int) -> int:
    """Rollout steps that cover the longest episode of the oracle: its path
    in forward steps, 60% more for turns and detours, plus a margin."""
    longest = max(e.geodesic_distance_m for e in episodes)
    return min(cap, int(math.ceil(1.6 * longest / ACTIONS.forward_m)) + 24)


PAPER_SNAPSHOTS = 343_294  # OVGs the paper trained on


def generate_ovgs(argv: list[str]) -> dict:
    parser = argparse.ArgumentParser(prog="ovgjax generate ovgs",
                                     description="Collect OVGs along shortest paths and store them as shards.")
    parser.add_argument("--preset", default="tiny", choices=sorted(PRESETS))
    parser.add_argument("--out", default=None, help="folder (default results/ovgs/<preset>)")
    parser.add_argument("--batch", type=int, default=16, help="episodes per rollout batch")
    parser.add_argument("--max-episodes", type=int, default=None,
                        help="collect at most this many episodes per split (and project the full time)")
    parser.add_argument("--time-budget", type=float, default=None,
                        help="seconds of collection in all, shared by the splits in proportion to their "
                             "episodes; each stops after the batch that overruns its share")
    parser.add_argument("--small-cameras", action="store_true", help="64x48 front, 16x24 panorama views")
    parser.add_argument("--max-nodes", type=int, default=OVGSpec.max_nodes)
    parser.add_argument("--front-candidates-only", action="store_true",
                        help="candidates only ahead (-30/0/+30 deg), not also in open panorama directions")
    args = parser.parse_args(argv)
    if args.batch < 1:
        parser.error(f"--batch must be positive, got {args.batch}")
    if args.time_budget is not None and args.time_budget <= 0:
        parser.error(f"--time-budget must be positive, got {args.time_budget}")
    preset = PRESETS[args.preset]
    out = Path(args.out or f"results/ovgs/{preset.name}")
    table = text_table()
    spec = OVGSpec(max_nodes=args.max_nodes, feat_dim=table.dim, panorama_candidates=not args.front_candidates_only)
    t0 = time.perf_counter()
    splits = {}
    for split in ("train", "val"):
        bar = Progress(len(house_seeds(preset, split)), f"{split} houses")
        episodes, houses, _ = generate_split(preset, split, progress=lambda d, t, m: bar.update(d))
        bar.close()
        splits[split] = (interleave(episodes), houses)
    print(f"houses and episodes in {time.perf_counter() - t0:.0f} s", flush=True)
    # One simulator, step budget and field shape for both splits: one compile.
    every = [e for eps, _ in splits.values() for e in eps]
    every_house = {s: h for _, houses in splits.values() for s, h in houses.items()}
    chosen = {k: eps[: args.max_episodes] for k, (eps, _) in splits.items()}
    cfg = fit_boxes(sim_config(args.small_cameras), every, every_house)
    steps = step_budget([e for eps in chosen.values() for e in eps], preset.max_steps)
    collect = fitted_collector(every, every_house, table, cfg, spec, steps, args.batch)
    report = {"preset": preset.name, "small_cameras": args.small_cameras, "batch": args.batch,
              "rollout_steps": steps, "time_budget_s": args.time_budget, "splits": {}}
    for split, (episodes, houses) in splits.items():
        total = len(episodes)
        share = None if args.time_budget is None else args.time_budget * total / len(every)
        bar = Progress(len(chosen[split]), f"{split} episodes")
        t0 = time.perf_counter()
        store, done = collect(chosen[split], houses, progress=lambda d, t: bar.update(d),
                              deadline=None if share is None else t0 + share)
        dt = time.perf_counter() - t0
        bar.close()
        config = {"preset": preset.name, "split": split, "sim": repr(cfg), "ovg": dataclasses.asdict(spec),
                  "rollout_steps": steps, "text_table_dim": table.dim}
        manifest = save_store(out / split, [store], config)
        n = manifest["snapshots"]
        rate = n / dt
        per_episode = n / max(done, 1)
        stats = {
            "episodes": done, "episodes_in_split": total, "houses": len({e.house_seed for e in episodes[:done]}),
            "snapshots": n, "snapshots_per_episode": per_episode,
            "bytes_on_disk": manifest["bytes_on_disk"], "bytes_per_snapshot": manifest["bytes_per_snapshot"],
            "bytes_per_snapshot_in_memory": nbytes(store) / max(n, 1),
            "naive_bytes_per_snapshot": manifest["naive_bytes_per_snapshot"], "seconds": dt,
            "snapshots_per_s": rate, "episodes_per_s": done / dt,
            "projected_seconds_for_split": dt * total / max(done, 1),
            # The first batch carries the compile, so these projections are upper bounds.
            "projected_seconds_for_paper_snapshots": PAPER_SNAPSHOTS / max(rate, 1e-9),
        }
        report["splits"][split] = stats
        print(f"{split}: {done}/{total} episodes ({stats['houses']} houses) -> {n} snapshots "
              f"({per_episode:.1f}/episode) in {dt:.0f} s ({rate:.1f}/s); "
              f"{stats['bytes_on_disk'] / 2**20:.2f} MiB on disk, {stats['bytes_per_snapshot']:.0f} B/snapshot "
              f"vs {stats['naive_bytes_per_snapshot']} B naive; projected: whole split "
              f"{stats['projected_seconds_for_split'] / 60:.1f} min, {PAPER_SNAPSHOTS:,} snapshots "
              f"{stats['projected_seconds_for_paper_snapshots'] / 60:.1f} min", flush=True)
        (out / "report.json").write_text(json.dumps(report, indent=1))
    return report
