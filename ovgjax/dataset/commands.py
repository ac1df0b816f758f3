"""``ovgjax generate ovgs``: OVGs along shortest paths, stored as shards."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path

from ovgjax.config import ACTIONS
from ovgjax.dataset.collect import collect, fit_boxes
from ovgjax.dataset.snapshots import nbytes
from ovgjax.dataset.storage import save_store
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.text import text_table
from ovgjax.progress import Progress
from ovgjax.scene.episodes import PRESETS, generate_split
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


def generate_ovgs(argv: list[str]) -> dict:
    parser = argparse.ArgumentParser(prog="ovgjax generate ovgs",
                                     description="Collect OVGs along shortest paths and store them as shards.")
    parser.add_argument("--preset", default="tiny", choices=sorted(PRESETS))
    parser.add_argument("--out", default=None, help="folder (default results/ovgs/<preset>)")
    parser.add_argument("--batch", type=int, default=16, help="episodes per rollout batch")
    parser.add_argument("--max-episodes", type=int, default=None,
                        help="collect at most this many episodes per split (and project the full time)")
    parser.add_argument("--small-cameras", action="store_true", help="64x48 front, 16x24 panorama views")
    parser.add_argument("--max-nodes", type=int, default=OVGSpec.max_nodes)
    parser.add_argument("--front-candidates-only", action="store_true",
                        help="candidates only ahead (-30/0/+30 deg), not also in open panorama directions")
    args = parser.parse_args(argv)
    if args.batch < 1:
        parser.error(f"--batch must be positive, got {args.batch}")
    preset = PRESETS[args.preset]
    out = Path(args.out or f"results/ovgs/{preset.name}")
    table = text_table()
    base_cfg = sim_config(args.small_cameras)
    spec = OVGSpec(max_nodes=args.max_nodes, feat_dim=table.dim, panorama_candidates=not args.front_candidates_only)
    report = {"preset": preset.name, "small_cameras": args.small_cameras, "splits": {}}
    for split in ("train", "val"):
        episodes, houses, _ = generate_split(preset, split)
        total = len(episodes)
        if args.max_episodes is not None:
            episodes = episodes[: args.max_episodes]
        steps = step_budget(episodes, preset.max_steps)
        cfg = fit_boxes(base_cfg, episodes, houses)
        bar = Progress(len(episodes), f"{split} episodes")
        t0 = time.perf_counter()
        store = collect(episodes, houses, table, cfg, spec, steps, batch=args.batch,
                        progress=lambda d, t: bar.update(d))
        dt = time.perf_counter() - t0
        bar.close()
        config = {"preset": preset.name, "split": split, "sim": repr(cfg), "ovg": dataclasses.asdict(spec),
                  "rollout_steps": steps, "text_table_dim": table.dim}
        manifest = save_store(out / split, [store], config)
        rate = store.snapshots.shape[0] / dt
        stats = {
            "episodes": len(episodes), "episodes_in_split": total, "snapshots": manifest["snapshots"],
            "bytes_on_disk": manifest["bytes_on_disk"], "bytes_per_snapshot": manifest["bytes_per_snapshot"],
            "bytes_per_snapshot_in_memory": nbytes(store) / max(store.snapshots.shape[0], 1),
            "naive_bytes_per_snapshot": manifest["naive_bytes_per_snapshot"], "seconds": dt,
            "snapshots_per_s": rate, "projected_seconds_for_split": dt * total / max(len(episodes), 1),
        }
        report["splits"][split] = stats
        print(f"{split}: {len(episodes)}/{total} episodes -> {stats['snapshots']} snapshots in {dt:.0f} s "
              f"({rate:.1f}/s); {stats['bytes_on_disk'] / 2**20:.2f} MiB on disk, "
              f"{stats['bytes_per_snapshot']:.0f} B/snapshot vs {stats['naive_bytes_per_snapshot']} B naive; "
              f"whole split: {stats['projected_seconds_for_split'] / 60:.1f} min projected")
    (out / "report.json").write_text(json.dumps(report, indent=1))
    return report
