"""``ovgjax bench warp``: the front camera through MJX-Warp's renderer and through ovgjax's JAX kernel.

At each batch size, B houses (tiled from ``--houses`` generated ones, one
house per world) are rendered at a free pose each by both renderers in the
same run: ``ovgjax.sim.warp_render`` (MuJoCo Warp's BVH ray caster; depth and
segmentation, RGB off) and ``render_view`` with culled ray casting (what the
rollout runs; RGB and every id image). Reported: frames/s of each and their
ratio, and whether they agree on these very frames (depth's largest
difference, the share of pixels with equal instance ids). Needs the ``warp``
extra; on a CPU Warp runs on its (slow) CPU backend.

    python experiments/bench_warp.py [--batches 4,16] [--scenes houses.npz]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_sim import _start_poses, generate_scenes, load_scenes_npz  # noqa: E402

from ovgjax.benchmark import machine_info, markdown_table, time_call, write_json  # noqa: E402
from ovgjax.cli.checks import int_list, positive_float, positive_int  # noqa: E402
from ovgjax.sim import SimConfig  # noqa: E402
from ovgjax.sim.render import render_scene, render_view  # noqa: E402
from ovgjax.sim.warp_render import available, box_ids, make_warp_front  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(
        prog="ovgjax bench warp",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description=__doc__.split("\n")[0],
    )
    parser.add_argument("--out", default="results/bench/warp.json", help="JSON file to write")
    parser.add_argument("--batches", type=int_list, default=None, help="comma-separated (default by backend)")
    parser.add_argument("--repeats", type=positive_int, default=3, help="timed runs (the median is reported)")
    parser.add_argument("--budget-s", type=positive_float, default=20.0, help="stop repeating after this many seconds")
    parser.add_argument("--houses", type=positive_int, default=8, help="distinct houses in the batch")
    parser.add_argument("--scenes", default=None, help="scene arrays .npz (see bench sim --save-scenes)")
    args = parser.parse_args(argv)
    if not available():
        parser.exit(2, "ovgjax bench warp: MJX's Warp implementation is not installed (pip install 'ovgjax[warp]')\n")
    gpu = jax.default_backend() == "gpu"
    cfg = SimConfig()
    cam = cfg.camera
    scenes = load_scenes_npz(args.scenes) if args.scenes else generate_scenes(args.houses, cfg)
    loaded = [render_scene(s) for s in scenes]
    batches = args.batches or ([256, 1024, 4096] if gpu else [4, 16])
    jax_front = jax.jit(jax.vmap(lambda sc, p: render_view(sc, p, cam, 64, cfg.render_candidates)))
    results, rows = [], []
    for b in batches:
        print(f"batch {b}", file=sys.stderr, flush=True)
        scene = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[loaded[i % len(loaded)] for i in range(b)])
        poses = jnp.asarray(_start_poses(scenes, b))
        warp_front = jax.jit(make_warp_front(cfg.max_boxes, cam, b))
        t_jax = time_call(lambda: jax_front(scene, poses), args.repeats, args.budget_s)
        t_warp = time_call(lambda: warp_front(scene, poses), args.repeats, args.budget_s)
        want = jax_front(scene, poses)
        depth, box = warp_front(scene, poses)
        _, instance, _ = box_ids(scene, box)
        row = {
            "batch": b,
            "jax": t_jax,
            "warp": t_warp,
            "jax_frames_per_s": b / t_jax["median_s"],
            "warp_frames_per_s": b / t_warp["median_s"],
            "speedup": t_jax["median_s"] / t_warp["median_s"],
            "depth_max_abs_diff_m": float(np.abs(np.asarray(depth) - np.asarray(want.depth)).max()),
            "instance_equal_share": float((np.asarray(instance) == np.asarray(want.instance)).mean()),
        }
        results.append(row)
        rows.append(
            [
                b,
                row["jax_frames_per_s"],
                row["warp_frames_per_s"],
                f"{row['speedup']:.2f}x",
                f"{row['depth_max_abs_diff_m']:.1e}",
                f"{row['instance_equal_share']:.4%}",
            ]
        )
        write_json(args.out, {"benchmark": "warp", "partial": True, "results": results})
    table = markdown_table(
        [
            "batch",
            "JAX kernel frames/s",
            "MJX-Warp frames/s",
            "Warp / JAX",
            "depth max |diff| m",
            "instance ids equal",
        ],
        rows,
    )
    machine = machine_info()
    print(
        f"\nmachine: {machine['processor']}, {machine['cpu_count']} cores, jax {machine['jax']} on "
        f"{machine['backend']} ({', '.join(machine['devices'])}); front camera {cam.width}x{cam.height}, "
        f"{cfg.max_boxes} box slots; JAX kernel with RGB and {cfg.render_candidates} boxes per column, "
        "Warp depth + segmentation"
    )
    print(table)
    payload = {"benchmark": "warp", "machine": machine, "results": results, "table": table}
    print(f"\nwrote {write_json(args.out, payload)}")
    return payload


if __name__ == "__main__":
    main()
