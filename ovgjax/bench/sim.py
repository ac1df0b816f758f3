"""``ovgjax bench sim``: env-steps per second of the batched simulator.

Three workloads, each a jitted ``lax.scan`` of ``--steps`` random actions over
a batch of different houses (``vmap`` over per-house model fields): physics
step alone; step + front RGB-D (with segmentation); step + front RGB-D + the
12-view panorama. Batches 1, 16, 64 on a CPU and 256, 1024, 4096 on a GPU by
default. Memory is XLA's compiled-program figure (arguments + outputs +
temporaries) and, on a GPU, the device's peak bytes in use.

The physics model of an action holds the ``PhysicsConfig.contact_boxes``
pieces nearest the base; ``--reference-contacts`` also times the step with
every piece in it. The sensors run the culled kernel (each image column tests its
``render_candidates`` nearest boxes); ``--reference-render`` also times the
full workload with every ray tested against every box, the kernel it
replaced (same images); ``--warp on`` times the sensor workloads once more
with MJX-Warp's BVH ray caster finding the hits (``SimConfig.renderer``).
Then the front camera's ray casting alone with both
kernels: rays/s, ray-box tests/s and FLOP/s (``FLOPS_PER_RAY_BOX`` a test,
``FLOPS_PER_COLUMN_BOX`` a column's footprint test) against the card's FP32
peak, the share of views that fell back to the reference, and the speed-up.

    ovgjax bench sim [--batches 1,16,64] [--scenes houses.npz]

``--scenes`` loads pre-generated scene arrays (see ``--save-scenes``), so a
machine without OpenCV can run it. ``--reference-solver IT,LS`` (default
MuJoCo's 100,50) also times the physics step with that many constraint-solver
and line-search iterations, against the project's own (``PhysicsConfig``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.bench import bench_parser, finish
from ovgjax.benchmark import machine_info, markdown_table, time_call, write_json
from ovgjax.checks import fail_unwritable, input_error, positive_int
from ovgjax.files import write_npz
from ovgjax.scene.arrays import SceneArrays
from ovgjax.sim import (
    FLOPS_PER_COLUMN_BOX,
    FLOPS_PER_RAY_BOX,
    SimConfig,
    SimParams,
    camera_rays,
    cast_rays,
    cast_view,
    load_scene,
    make_sim,
    sim_config,
)

# FP32 (non-tensor) peak of the cards this project is measured on, FLOP/s.
FP32_PEAK = {"H100": 66.9e12, "H200": 66.9e12}
MODES = ("step", "step+front", "step+front+pano")


def _card_peak() -> float | None:
    kind = jax.devices()[0].device_kind
    for name, peak in FP32_PEAK.items():
        if name in kind:
            return peak
    return None


def generate_scenes(n: int, cfg: SimConfig) -> list[SceneArrays]:
    from ovgjax.scene import generate_house, scene_arrays

    return [scene_arrays(generate_house(seed), cfg.max_boxes) for seed in range(n)]


def save_scenes(path: str, scenes: list[SceneArrays]) -> None:
    write_npz(path, {f: np.stack([getattr(s, f) for s in scenes]) for f in SceneArrays._fields}, compressed=True)


def load_scenes_npz(path: str) -> list[SceneArrays]:
    """The houses of a ``--save-scenes`` file.

    Raises:
      SystemExit (2): naming the file when it is damaged, lacks a field of
        ``SceneArrays`` (another program's file, or one saved before a field
        was added) or holds no house.
    """
    from ovgjax.files import read_npz

    remedy = "save the scenes again with `ovgjax bench sim --save-scenes FILE`"
    try:
        data = read_npz(path, remedy)
    except ValueError as err:
        raise input_error(f"ovgjax bench: --scenes {err}") from None
    absent = [f for f in SceneArrays._fields if f not in data]
    if absent:
        raise input_error(f"ovgjax bench: --scenes {path}: not ovgjax scene arrays (no {', '.join(absent)}); {remedy}")
    n = data["valid"].shape[0] if data["valid"].ndim == 2 else 0
    if n == 0 or any(data[f].shape[:1] != (n,) for f in SceneArrays._fields):
        raise input_error(f"ovgjax bench: --scenes {path}: holds no house (or fields of unequal counts); {remedy}")
    return [SceneArrays(*(data[f][i] for f in SceneArrays._fields)) for i in range(n)]


def _start_poses(scenes: list[SceneArrays], batch: int) -> np.ndarray:
    """A free start pose per environment: near the centre of a room's floor."""
    from ovgjax.scene.vocab import vocab

    floor = vocab().floor_id
    poses = []
    for i in range(batch):
        s = scenes[i % len(scenes)]
        floors = np.flatnonzero(s.valid & (s.class_id == floor))
        f = floors[(i // len(scenes)) % len(floors)]
        poses.append([s.centre[f, 0], s.centre[f, 1], 0.1 * i])
    return np.array(poses, np.float32)


def bench_batch(
    sim,
    loaded,
    scenes,
    batch: int,
    steps: int,
    repeats: int,
    budget_s: float,
    modes: tuple[str, ...] = MODES,
    label: str = "",
) -> list[dict]:
    idx = [i % len(loaded) for i in range(batch)]
    env = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[loaded[i] for i in idx])
    params = SimParams(jnp.ones(batch), jnp.ones(batch))  # noise on: the full cost
    state0 = jax.jit(jax.vmap(sim.reset))(env, jnp.asarray(_start_poses(scenes, batch)), params)
    out = []
    for mode in modes:

        def rollout(state, key, mode=mode):
            def body(carry, k):
                st, acc = carry
                k_act, k_step, k_obs = jax.random.split(k, 3)
                actions = jax.random.randint(k_act, (batch,), 1, 4)
                st, _ = jax.vmap(sim.step)(st, actions, jax.random.split(k_step, batch))
                keys = jax.random.split(k_obs, batch)
                if mode == "step+front":
                    acc = acc + jnp.sum(sim.observe_front_batch(st, keys).depth)
                elif mode == "step+front+pano":
                    obs = sim.observe_batch(st, keys)
                    acc = acc + jnp.sum(obs.front.depth) + jnp.sum(obs.panorama.depth)
                return (st, acc + jnp.sum(st.pose)), None

            (state, acc), _ = jax.lax.scan(body, (state, jnp.float32(0)), jax.random.split(key, steps))
            return state, acc

        fn = jax.jit(rollout)
        key = jax.random.key(0)
        program_bytes = None
        try:
            compiled = fn.lower(state0, key).compile()
            mem = compiled.memory_analysis()
            if mem is not None:
                program_bytes = int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
            t = time_call(lambda: compiled(state0, key), repeats, budget_s)
        except Exception as err:  # an out-of-memory batch is a result, not a crash
            if "RESOURCE_EXHAUSTED" not in str(err) and "out of memory" not in str(err).lower():
                raise
            out.append(
                {
                    "mode": mode + label,
                    "batch": batch,
                    "steps": steps,
                    "error": "out of memory",
                    "program_bytes": program_bytes,
                }
            )
            print(f"  {mode + label:>16} batch {batch:5d}: out of memory ({program_bytes} bytes)", file=sys.stderr)
            continue
        stats = jax.devices()[0].memory_stats() or {}
        out.append(
            {
                "mode": mode + label,
                "batch": batch,
                "steps": steps,
                "time": t,
                "env_steps_per_s": batch * steps / t["median_s"],
                "program_bytes": program_bytes,
                "device_peak_bytes": stats.get("peak_bytes_in_use"),
            }
        )
        print(
            f"  {mode + label:>16} batch {batch:5d}: {out[-1]['env_steps_per_s']:10.1f} env-steps/s",
            file=sys.stderr,
            flush=True,
        )
    return out


def bench_rays(sim, loaded, scenes, batch: int, repeats: int, budget_s: float) -> list[dict]:
    """The front camera's ray casting alone, both kernels: every ray against
    every box (``cast_rays``, the reference) and each column's candidates
    (``cast_view``, what the simulator runs when ``render_candidates`` > 0)."""
    cfg = sim.config
    idx = [i % len(loaded) for i in range(batch)]
    render = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[loaded[i].render for i in idx])
    poses = jnp.asarray(_start_poses(scenes, batch))
    dirs_cam, _ = camera_rays(cfg.camera)
    cam = cfg.camera
    k = cfg.render_candidates or 16
    peak = _card_peak()

    def rays(pose):
        c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
        rot = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        origin = jnp.array([pose[0], pose[1], cam.mount_height_m])
        return origin, jnp.asarray(dirs_cam) @ rot.T

    def every_box(scene, pose):
        origin, dirs = rays(pose)
        t, box = cast_rays(scene, origin, dirs, cfg.render_chunk)
        return t, box, jnp.array(False)

    def culled(scene, pose):
        origin, dirs = rays(pose)
        return cast_view(scene, origin, dirs.reshape(cam.height, cam.width, 3), k, cfg.render_chunk)

    n_rays = batch * dirs_cam.shape[0]
    kernels = [
        ("every box", every_box, n_rays * cfg.max_boxes, n_rays * cfg.max_boxes * FLOPS_PER_RAY_BOX),
        (
            f"{k} per column",
            culled,
            n_rays * k,
            n_rays * k * FLOPS_PER_RAY_BOX + batch * cam.width * cfg.max_boxes * FLOPS_PER_COLUMN_BOX,
        ),
    ]
    out = []
    for name, one, tests, flops in kernels:
        fn = jax.jit(jax.vmap(one))
        t = time_call(lambda fn=fn: fn(render, poses), repeats, budget_s)
        _, _, fell_back = fn(render, poses)
        sec = t["median_s"]
        out.append(
            {
                "kernel": name,
                "batch": batch,
                "rays_per_env": int(dirs_cam.shape[0]),
                "boxes": cfg.max_boxes,
                "rays_per_s": n_rays / sec,
                "tests_per_s": tests / sec,
                "flop_per_s": flops / sec,
                "fp32_peak_flop_per_s": peak,
                "fraction_of_peak": None if peak is None else flops / sec / peak,
                "fallback_views": float(np.mean(np.asarray(fell_back))),
                "time": t,
            }
        )
    out[1]["speedup"] = out[0]["time"]["median_s"] / out[1]["time"]["median_s"]
    return out


def _parser():
    parser = bench_parser(
        "sim",
        __doc__,
        "results/bench/sim.json",
        batches=None,
        steps=(None, "actions per timed rollout"),
        repeats=3,
        budget_s=30.0,
        houses=8,
    )
    parser.add_argument("--scenes", default=None, help="load scene arrays from this .npz")
    parser.add_argument("--save-scenes", default=None, help="write the generated scene arrays here and exit")
    parser.add_argument("--modes", default=",".join(MODES), help=f"comma-separated, of {', '.join(MODES)}")
    parser.add_argument(
        "--reference-solver",
        default="100,50",
        help="IT,LS: also time the physics step with this solver (MuJoCo's default); 'none' skips",
    )
    parser.add_argument(
        "--reference-contacts",
        choices=("on", "off"),
        default="on",
        help="also time the physics step with every physics piece in the model (not the nearest)",
    )
    parser.add_argument(
        "--reference-render",
        choices=("on", "off"),
        default="on",
        help="also time step+front+pano with every ray tested against every box",
    )
    parser.add_argument(
        "--warp",
        choices=("on", "off"),
        default="off",
        help="also time the sensor workloads with MJX-Warp's ray caster (SimConfig.renderer='warp'; the warp extra)",
    )
    parser.add_argument(
        "--small-cameras",
        action="store_true",
        help="the CPU studies' cameras (64x48 front, 16x24 panorama views; ovgjax eval --small-cameras)",
    )
    return parser


def _tables(results: list[dict], rays: list[dict]) -> tuple[str, str]:
    """The workloads' table and the ray kernels' table."""
    rows = []
    for r in results:
        mib = "-" if r["program_bytes"] is None else r["program_bytes"] / 2**20
        if "error" in r:
            rows.append([r["mode"], r["batch"], r["error"], "-", mib, "-"])
            continue
        rows.append(
            [
                r["mode"],
                r["batch"],
                r["env_steps_per_s"],
                1e3 * r["time"]["median_s"] / r["steps"],
                mib,
                "-" if r["device_peak_bytes"] is None else r["device_peak_bytes"] / 2**20,
            ]
        )
    table = markdown_table(
        ["workload", "batch", "env-steps/s", "ms per batched step", "program MiB", "device peak MiB"], rows
    )
    ray_rows = [
        [
            r["kernel"],
            r["batch"],
            r["rays_per_env"],
            r["boxes"],
            r["rays_per_s"],
            r["tests_per_s"],
            r["flop_per_s"] / 1e12,
            "-" if r["fp32_peak_flop_per_s"] is None else f"{r['fraction_of_peak']:.1%}",
            f"{r['fallback_views']:.1%}",
            f"{r['speedup']:.2f}x" if "speedup" in r else "1x",
        ]
        for r in rays
    ]
    ray_table = markdown_table(
        [
            "kernel",
            "batch",
            "rays/env",
            "boxes",
            "rays/s",
            "ray-box tests/s",
            "TFLOP/s",
            "of FP32 peak",
            "views fallen back",
            "speed-up",
        ],
        ray_rows,
    )
    return table, ray_table


def _print_ratios(cfg, batches: list[int], rate: dict, speedups: list[dict], own: str, ref_label: str) -> None:
    """Each workload against its reference, at every batch where both ran."""
    for b in batches:
        pair = ("step+front+pano", b), ("step+front+pano [every box]", b)
        if set(pair) <= rate.keys():
            print(f"sensors' culled ray casting against every box: {rate[pair[0]] / rate[pair[1]]:.2f}x at batch {b}")
    for b in batches:
        for mode in ("step+front", "step+front+pano"):
            pair = (mode, b), (mode + " [warp]", b)
            if set(pair) <= rate.keys():
                print(
                    f"{mode}, MJX-Warp's ray caster against ovgjax's: {rate[pair[1]] / rate[pair[0]]:.2f}x at batch {b}"
                )
    for b in batches:
        pair = ("step", b), ("step [every piece]", b)
        if set(pair) <= rate.keys():
            print(
                f"physics step, the {cfg.physics.contact_boxes} pieces nearest the base against every piece: "
                f"{rate[pair[0]] / rate[pair[1]]:.2f}x at batch {b}"
            )
    for sp in speedups:
        print(f"physics step, solver {own} against{ref_label}: {sp['speedup']:.2f}x at batch {sp['batch']}")


def _references(parser, args, cfg: SimConfig) -> dict:
    """The simulators timed beside ``cfg``'s, each None where its flag is off:
    ``solver`` (other solver iterations) with its label, ``every_piece``
    (contacts against every piece), ``every_box`` (every ray against every
    box) and ``warp`` (MJX-Warp's renderer)."""
    solver, label = None, ""
    if args.reference_solver != "none":
        try:
            it, ls = (positive_int(x) for x in args.reference_solver.split(","))
        except (ValueError, argparse.ArgumentTypeError):
            parser.error(f"--reference-solver takes IT,LS (positive integers) or none, got {args.reference_solver!r}")
        solver = make_sim(
            dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, solver_iterations=it, ls_iterations=ls))
        )
        label = f" [solver {it}/{ls}]"
    every_piece = None
    if args.reference_contacts == "on":
        every_piece = make_sim(dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, contact_boxes=0)))
    return {
        "solver": solver,
        "solver_label": label,
        "every_piece": every_piece,
        "every_box": make_sim(dataclasses.replace(cfg, render_candidates=0)) if args.reference_render == "on" else None,
        "warp": make_sim(dataclasses.replace(cfg, renderer="warp")) if args.warp == "on" else None,
    }


def _sim_rows(args, sim, refs: dict, loaded, scenes, batches, steps: int, modes) -> list[dict]:
    """Each batch's rows: ``sim`` in every mode, then each reference in the
    modes it is compared in (written to ``args.out`` after every batch)."""
    time_batch = lambda s, b, m, label="": bench_batch(
        s, loaded, scenes, b, steps, args.repeats, args.budget_s, m, label
    )
    results = []
    for b in batches:
        print(f"batch {b}", file=sys.stderr, flush=True)
        results += time_batch(sim, b, modes)
        if refs["solver"] is not None:
            results += time_batch(refs["solver"], b, ("step",), refs["solver_label"])
        if refs["every_piece"] is not None and "step" in modes:
            results += time_batch(refs["every_piece"], b, ("step",), " [every piece]")
        if refs["every_box"] is not None and "step+front+pano" in modes:
            results += time_batch(refs["every_box"], b, ("step+front+pano",), " [every box]")
        sensed = tuple(m for m in modes if m != "step")
        if refs["warp"] is not None and sensed:
            results += time_batch(refs["warp"], b, sensed, " [warp]")
        # Written after every batch, so a run stopped at a time limit keeps what it measured.
        write_json(args.out, {"benchmark": "sim", "partial": True, "results": results})
    return results


def main(argv: list[str] | None = None) -> dict:
    parser = _parser()
    args = parser.parse_args(argv)
    fail_unwritable(parser, "--out", args.out, folder=False)
    if args.warp == "on":
        from ovgjax.sim.warp_render import MISSING, available

        if not available():
            parser.exit(2, f"ovgjax bench sim: --warp on: {MISSING}\n")
    gpu = jax.default_backend() == "gpu"
    cfg = sim_config(args.small_cameras)
    if args.save_scenes:
        save_scenes(args.save_scenes, generate_scenes(args.houses, cfg))
        print(f"wrote {args.save_scenes}")
        return {}
    scenes = load_scenes_npz(args.scenes) if args.scenes else generate_scenes(args.houses, cfg)
    batches = args.batches or ([256, 1024, 4096] if gpu else [1, 16, 64])
    steps = args.steps or (8 if gpu else 2)
    modes = tuple(m.strip() for m in args.modes.split(",") if m.strip())
    if any(m not in MODES for m in modes):
        parser.error(f"--modes takes {', '.join(MODES)}, got {args.modes!r}")
    refs = _references(parser, args, cfg)
    sim = make_sim(cfg)
    loaded = [load_scene(s, cfg) for s in scenes]
    results = _sim_rows(args, sim, refs, loaded, scenes, batches, steps, modes)
    rays = []
    for b in batches:
        rays += bench_rays(sim, loaded, scenes, b, args.repeats, args.budget_s)
        write_json(args.out, {"benchmark": "sim", "partial": True, "results": results, "rays": rays})
    table, ray_table = _tables(results, rays)
    own, ref_label = f"{cfg.physics.solver_iterations}/{cfg.physics.ls_iterations}", refs["solver_label"]
    rate = {(r["mode"], r["batch"]): r["env_steps_per_s"] for r in results if "error" not in r}
    speedups = [
        {"batch": b, "speedup": rate[("step", b)] / rate[("step" + ref_label, b)]}
        for b in batches
        if refs["solver"] is not None and {("step", b), ("step" + ref_label, b)} <= rate.keys()
    ]
    machine = machine_info()
    print(
        f"\nmachine: {machine['processor']}, {machine['cpu_count']} cores, jax {machine['jax']} "
        f"on {machine['backend']} ({', '.join(machine['devices'])}); camera "
        f"{cfg.camera.width}x{cfg.camera.height}, panorama 12x{cfg.panorama_view.width}x"
        f"{cfg.panorama_view.height}, {cfg.max_boxes} boxes, {cfg.physics.substeps} physics sub-steps"
    )
    print(table)
    _print_ratios(cfg, batches, rate, speedups, own, ref_label)
    print("\nray casting alone, front camera (both kernels give the same image):")
    print(ray_table)
    payload = {
        "benchmark": "sim",
        "machine": machine,
        "config": repr(cfg),
        "results": results,
        "rays": rays,
        "table": table,
        "ray_table": ray_table,
        "solver": own,
        "solver_speedups": speedups,
    }
    finish(args.out, payload)
    return payload


if __name__ == "__main__":
    main()
