"""``ovgjax bench warp``: the sensors through MJX-Warp's ray caster and through ovgjax's JAX kernel.

At each batch size, B houses (tiled from ``--houses`` generated ones, one
house per world) are observed at a free pose each by two simulators in the
same run, differing only in ``SimConfig.renderer``: ``jax`` (culled ray
casting, what CPUs run) and ``warp`` (MuJoCo Warp's BVH finds each pixel's
hit, ovgjax's shading colours it: ``ovgjax.sim.warp_render``). Each view is
timed alone, the front camera and the 12-view panorama, noise off. Reported:
frames/s of each and their ratio, and whether they agree on these very
frames (depth's largest difference, the share of pixels with equal instance
ids and with equal RGB). Needs the ``warp`` extra; on a CPU Warp runs on its
(slow) CPU backend.

    ovgjax bench warp [--batches 4,16] [--scenes houses.npz]
"""

from __future__ import annotations

import dataclasses
import sys

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.bench import bench_parser, finish
from ovgjax.bench.sim import _start_poses, generate_scenes, load_scenes_npz
from ovgjax.benchmark import machine_info, markdown_table, time_call, write_json
from ovgjax.checks import fail_unwritable
from ovgjax.sim import SimConfig, SimParams, load_scene, make_sim
from ovgjax.sim.warp_render import MISSING, available


def _compare_views(args, sims: dict, loaded, scenes, b: int) -> list[dict]:
    """Both ray casters on ``b`` environments, the front camera and the
    panorama: frames/s of each, the ratio and how far their images differ."""
    env = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[loaded[i % len(loaded)] for i in range(b)])
    starts = jnp.asarray(_start_poses(scenes, b))
    clean = SimParams(jnp.zeros(b), jnp.zeros(b))
    keys = jax.random.split(jax.random.key(0), b)
    rows = []
    for view in ("front", "panorama"):
        frames = b * (1 if view == "front" else 12)
        row = {"batch": b, "view": view, "frames": frames}
        got = {}
        for name, sim in sims.items():
            state = jax.jit(jax.vmap(sim.reset))(env, starts, clean)
            fn = jax.jit(sim.observe_front_batch if view == "front" else sim.observe_panorama_batch)
            row[name] = time_call(lambda fn=fn, st=state: fn(st, keys), args.repeats, args.budget_s)
            row[f"{name}_frames_per_s"] = frames / row[name]["median_s"]
            got[name] = jax.tree_util.tree_map(np.asarray, fn(state, keys))
        a, w = got["jax"], got["warp"]
        row["speedup"] = row["jax"]["median_s"] / row["warp"]["median_s"]
        row["depth_max_abs_diff_m"] = float(np.abs(a.depth - w.depth).max())
        row["instance_equal_share"] = float((a.instance == w.instance).mean())
        row["rgb_equal_share"] = float((a.rgb == w.rgb).all(-1).mean())
        rows.append(row)
    return rows


_HEAD = (
    "batch",
    "view",
    "JAX kernel frames/s",
    "MJX-Warp frames/s",
    "Warp / JAX",
    "depth max |diff| m",
    "instance ids equal",
    "RGB equal",
)


def _table_row(row: dict) -> list:
    return [
        row["batch"],
        row["view"],
        row["jax_frames_per_s"],
        row["warp_frames_per_s"],
        f"{row['speedup']:.2f}x",
        f"{row['depth_max_abs_diff_m']:.1e}",
        f"{row['instance_equal_share']:.4%}",
        f"{row['rgb_equal_share']:.4%}",
    ]


def main(argv: list[str] | None = None) -> dict:
    parser = bench_parser(
        "warp",
        __doc__,
        "results/bench/warp.json",
        batches=None,
        repeats=3,
        budget_s=20.0,
        houses=8,
    )
    parser.add_argument("--scenes", default=None, help="scene arrays .npz (see bench sim --save-scenes)")
    args = parser.parse_args(argv)
    fail_unwritable(parser, "--out", args.out, folder=False)
    if not available():
        parser.exit(2, f"ovgjax bench warp: {MISSING}\n")
    gpu = jax.default_backend() == "gpu"
    cfg = SimConfig()
    sims = {name: make_sim(dataclasses.replace(cfg, renderer=name)) for name in ("jax", "warp")}
    scenes = load_scenes_npz(args.scenes) if args.scenes else generate_scenes(args.houses, cfg)
    loaded = [load_scene(s, cfg) for s in scenes]
    results = []
    for b in args.batches or ([256, 1024, 4096] if gpu else [4, 16]):
        print(f"batch {b}", file=sys.stderr, flush=True)
        results += _compare_views(args, sims, loaded, scenes, b)
        write_json(args.out, {"benchmark": "warp", "partial": True, "results": results})
    table = markdown_table(_HEAD, [_table_row(r) for r in results])
    machine = machine_info()
    print(
        f"\nmachine: {machine['processor']}, {machine['cpu_count']} cores, jax {machine['jax']} on "
        f"{machine['backend']} ({', '.join(machine['devices'])}); front camera {cfg.camera.width}x"
        f"{cfg.camera.height}, panorama 12x{cfg.panorama_view.width}x{cfg.panorama_view.height}, {cfg.max_boxes} "
        f"box slots; JAX kernel with {cfg.render_candidates} boxes per column; Warp depth + segmentation, "
        "ovgjax's shading"
    )
    print(table)
    payload = {"benchmark": "warp", "machine": machine, "results": results, "table": table}
    finish(args.out, payload)
    return payload


if __name__ == "__main__":
    main()
