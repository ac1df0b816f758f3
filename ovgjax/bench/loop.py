"""``ovgjax bench loop``: the OVG-Nav loop on real episodes, against another commit's loop.

The loop as the CPU studies run it: a split's first ``--batch`` episodes
(one per house in turn), the clean gated rollout of ``ovgjax eval``
(OVG-Nav with a ``--layers`` x ``--width`` OVGNet of random weights,
decision slots for ``--decide-share`` of the batch, online scores against
the oracle's field), small cameras unless ``--full-cameras``. Each commit's
loop runs in a process of its own without the persistent compilation cache:
this tree's, and with ``--against REV`` the one of commit REV from a
temporary git worktree, on the same pickled episodes. Each reports trace and
lowering, XLA compile and first-run seconds, the median of ``--repeats``
timed runs (env-steps/s steady, and with compiling: the first call
included), the program's temporary memory and the process's peak resident
memory, then the physics step alone and with the front camera from the
rollout's final states (ms and temporary memory). Each saves every
episode's result (poses, actions, stops, waits, decisions, values, online
scores, OVG node counts): the table says whether the two commits' results
are equal bit for bit.

    ovgjax bench loop [--against 51b4825] [--batch 64] [--steps 48] [--preset mp3d-like --split val]

``--against-xla-flags FLAGS`` runs this tree's loop a second time with
``XLA_FLAGS=FLAGS`` as the reference instead of another commit's (XLA's
default MLIR fusion emitters, which the commands use, against the classic ones
that the test suite sets: ``--against-xla-flags=--xla_cpu_use_fusion_emitters=false``).
``--against-tree DIR`` takes the reference from a folder that holds another
tree of ovgjax, for a machine without the history (a device's copy of the
working tree has no ``.git``): ``git archive REV | tar -x -C DIR`` here,
then send DIR along. ``--rounds N``
runs each process N times in turn and reports the medians, since one compile
on a shared machine is noisy.

The worker (``_worker``, this file loaded by path in a process of its own) imports only what the project has had since
51b4825, so that commit can be the reference.
"""

from __future__ import annotations

import json
import os
import pickle
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
_RESULTS = ("poses", "actions", "stopped", "stop_step", "travelled", "waits", "decisions", "online", "count", "values")


def _worker(spec: dict) -> dict:
    """One commit's loop (runs with that commit's ovgjax on the path)."""
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import jax
    import jax.numpy as jnp
    import numpy as np

    from ovgjax.model import ovgnet
    from ovgjax.model.ovgnet import OVGNetConfig
    from ovgjax.nav.ovgnav import NavInputs, make_ovgnav_policy
    from ovgjax.nav.values import ovgnet_values
    from ovgjax.ovg.graph import OVGSpec
    from ovgjax.perception.features import MU_GEOMETRY, goal_tables, make_encoder
    from ovgjax.perception.text import text_table
    from ovgjax.rollout import batch_inputs, fit_boxes, make_rollout
    from ovgjax.sim import SimParams, make_sim, sim_config

    with open(spec["episodes"], "rb") as f:
        eps, houses = pickle.load(f)
    b, steps = len(eps), spec["steps"]
    cfg = fit_boxes(sim_config(spec["small_cameras"]), eps, houses)
    scenes, starts, fields, t = batch_inputs(eps, houses, cfg)
    table = text_table()
    ovg_spec = OVGSpec(max_nodes=spec["max_nodes"], feat_dim=table.dim, panorama_candidates=True)
    model = OVGNetConfig(
        visual_dim=ovg_spec.num_placeholders * table.dim,
        psi_dim=ovg_spec.num_placeholders,
        mu_dim=MU_GEOMETRY + table.dim,
        num_layers=spec["layers"],
        width=spec["width"],
    )
    params = ovgnet.init(jax.random.key(0), model)
    values = ovgnet_values(params, model, goal_tables(table))
    policy = make_ovgnav_policy(
        cfg.camera,
        make_encoder(table),
        values,
        ovg_spec,
        pano_camera=cfg.panorama_view,
        label_grid=(t.origin_xy, t.cell_size_m),
    )
    inputs = NavInputs(jnp.array([e.goal_category for e in eps], jnp.int32), starts, fields)
    clean = SimParams(jnp.zeros(b), jnp.zeros(b))
    run = make_rollout(make_sim(cfg), policy, steps, decide_share=spec["decide_share"])
    args = (scenes, starts, clean, inputs, jax.random.key(0))
    t0 = time.perf_counter()
    lowered = run.lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    res = jax.block_until_ready(compiled(*args))
    t3 = time.perf_counter()
    runs = []
    for _ in range(spec["repeats"]):
        s = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - s)
    steady = float(np.median(runs))
    waits = int(np.asarray(res.waits).sum())
    env_steps = b * steps - waits
    mem = compiled.memory_analysis()
    sensors = _step_front(jax, jnp, np, make_sim(cfg), res.final, b)
    ps = res.policy_state
    arrays = {
        "poses": res.poses,
        "actions": res.actions,
        "stopped": res.stopped,
        "stop_step": res.stop_step,
        "travelled": res.travelled_m,
        "waits": res.waits,
        "decisions": ps.decisions,
        "online": getattr(ps, "record", ps).online,  # NavRecord since 51e5462
        "count": ps.ovg.count,
        "values": ps.values,
    }
    np.savez(spec["results"], **{k: np.asarray(v) for k, v in arrays.items()})
    return {
        "trace_lower_s": t1 - t0,
        "compile_s": t2 - t1,
        "first_run_s": t3 - t2,
        "runs_s": runs,
        "steady_s": steady,
        "ms_per_step": 1e3 * steady / steps,
        "env_steps": env_steps,
        "env_steps_per_s": env_steps / steady,
        "with_compile_env_steps_per_s": env_steps / (t3 - t0),
        "temp_mib": mem.temp_size_in_bytes / 2**20 if mem else None,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "boxes": cfg.max_boxes,
        "sensors": sensors,
    }


def _step_front(jax, jnp, np, sim, state, b: int) -> dict:
    """The physics step alone and with the front camera, from the rollout's
    final states: median ms of 5 calls and the program's temporary memory."""
    keys = jax.random.split(jax.random.key(1), b)
    acts = jnp.ones(b, jnp.int32)

    def step(s, a, k):
        return jax.vmap(sim.step)(s, a, k)[0]

    def step_front(s, a, k):
        s = step(s, a, k)
        return s, sim.observe_front_batch(s, k)

    out = {}
    for name, f in (("step", step), ("step+front", step_front)):
        c = jax.jit(f).lower(state, acts, keys).compile()
        mem = c.memory_analysis()
        jax.block_until_ready(c(state, acts, keys))
        runs = []
        for _ in range(5):
            s = time.perf_counter()
            jax.block_until_ready(c(state, acts, keys))
            runs.append(time.perf_counter() - s)
        out[name] = {"ms": 1e3 * float(np.median(runs)), "temp_mib": mem.temp_size_in_bytes / 2**20 if mem else None}
    return out


def _run_commit(label: str, tree: Path, spec: dict, folder: Path, xla_flags: str | None = None) -> dict:
    out = folder / f"{label}.json"
    spec = {**spec, "results": str(folder / f"{label}.npz")}
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    if xla_flags is not None:
        env["XLA_FLAGS"] = xla_flags
    print(f"{label}: compiling and running the loop ({tree})", file=sys.stderr, flush=True)
    # This file, loaded by path under a name of its own: with the other commit's ovgjax first on the path
    # (cwd and PYTHONPATH), and not run as a script, whose folder would shadow stdlib modules (signal).
    cmd = [sys.executable, "-c", _WORKER, str(Path(__file__).resolve()), json.dumps(spec), str(out)]
    proc = subprocess.run(cmd, env=env, cwd=tree)
    if proc.returncode != 0:
        raise SystemExit(f"ovgjax bench loop: the loop of {label} failed (exit {proc.returncode})")
    return json.loads(out.read_text())


def _equal(a: Path, b: Path) -> list[str]:
    """Names of the results that differ between two saved runs."""
    import numpy as np

    x, y = np.load(a), np.load(b)
    return [k for k in _RESULTS if not np.array_equal(x[k], y[k], equal_nan=True)]


def _revision(rev: str) -> str:
    try:
        proc = subprocess.run(
            ["git", "rev-parse", "--verify", f"{rev}^{{commit}}"], cwd=ROOT, capture_output=True, text=True
        )
    except OSError:  # no git on this machine
        return ""
    return proc.stdout.strip() if proc.returncode == 0 else ""


def _interleaved(episodes: list) -> list:
    """The episodes house by house in turn: each house's first, then each one's second, ..."""
    by_house: dict[int, list] = {}
    for e in episodes:
        by_house.setdefault(e.house_seed, []).append(e)
    seeds = sorted(by_house)
    order = [e for k in range(max(map(len, by_house.values()))) for s in seeds for e in by_house[s][k : k + 1]]
    return order


def _median_of_rounds(runs: list[dict]) -> dict:
    """One process's rounds as one row: the median of each timing, every
    round's compile and steady seconds beside it, the rest from the first."""
    from statistics import median

    row = dict(runs[0])
    for key in (
        "trace_lower_s",
        "compile_s",
        "first_run_s",
        "steady_s",
        "ms_per_step",
        "env_steps_per_s",
        "with_compile_env_steps_per_s",
        "peak_rss_mib",
    ):
        row[key] = float(median(r[key] for r in runs))
    row["rounds"] = [{"compile_s": r["compile_s"], "steady_s": r["steady_s"]} for r in runs]
    return row


def _tables(rows: dict, ref_label: str | None, batch: int) -> tuple[str, str]:
    """The loop's table (each run's compile and steady speed, the
    speed-up against the row ``ref_label``) and the sensors' table."""
    from ovgjax.benchmark import markdown_table

    table = []
    ref = rows[ref_label] if ref_label else None
    for label, r in rows.items():
        table.append(
            [
                label,
                f"{r['trace_lower_s']:.1f}",
                f"{r['compile_s']:.1f}",
                f"{r['ms_per_step']:.0f}",
                f"{r['env_steps_per_s']:.1f}",
                f"{r['with_compile_env_steps_per_s']:.1f}",
                f"{r['temp_mib']:.0f}" if r["temp_mib"] is not None else "-",
                f"{r['peak_rss_mib']:.0f}",
                f"{r['env_steps_per_s'] / ref['env_steps_per_s']:.2f}x" if ref else "-",
                f"{ref['compile_s'] / r['compile_s']:.2f}x" if ref else "-",
            ]
        )
    header = [
        "commit",
        "trace+lower s",
        "compile s",
        "ms per batched step",
        "env-steps/s",
        "with compiling",
        "program temp MiB",
        "peak RSS MiB",
        "speed-up",
        "compile speed-up",
    ]
    text = markdown_table(header, table)
    sensor_rows = []
    for label, r in rows.items():
        s = r["sensors"]
        per_env = s["step+front"]["temp_mib"] * 1024 / batch if s["step+front"]["temp_mib"] is not None else None
        sensor_rows.append(
            [
                label,
                f"{s['step']['ms']:.0f}",
                f"{s['step+front']['ms']:.0f}",
                f"{s['step+front']['temp_mib']:.1f}" if per_env is not None else "-",
                f"{per_env:.0f}" if per_env is not None else "-",
            ]
        )
    sensor_header = ["commit", "step ms", "step+front ms", "step+front temp MiB", "KiB an environment"]
    sensor_text = markdown_table(sensor_header, sensor_rows)
    return text, sensor_text


def _parser():
    # Imported here, not at the top: the worker loads this file with another commit's ovgjax.
    from ovgjax.bench import bench_parser
    from ovgjax.checks import add_graph_flags, positive_int

    parser = bench_parser("loop", __doc__, "results/bench/loop.json", steps=(48, "rollout steps"), repeats=3)
    parser.add_argument("--against", default=None, help="git revision whose loop runs beside this tree's")
    parser.add_argument("--preset", default="mp3d-like", help="house preset of the episodes")
    parser.add_argument("--split", default="val", help="split whose first episodes run")
    parser.add_argument("--batch", type=positive_int, default=64, help="environments (episodes) in the batch")
    parser.add_argument("--layers", type=positive_int, default=3, help="OVGNet GCN layers")
    parser.add_argument("--width", type=positive_int, default=128, help="OVGNet GCN width")
    add_graph_flags(parser, decide_share=0.25, decide_help="decision slots as a share of the batch")
    parser.add_argument("--full-cameras", action="store_true", help="the full cameras instead of the CPU studies'")
    parser.add_argument(
        "--against-xla-flags",
        default=None,
        metavar="FLAGS",
        help="run this tree's loop again with XLA_FLAGS=FLAGS as the reference (instead of --against)",
    )
    parser.add_argument(
        "--against-tree",
        default=None,
        metavar="DIR",
        help="a folder holding another tree of ovgjax (git archive REV) whose loop runs beside this tree's",
    )
    parser.add_argument("--rounds", type=positive_int, default=1, help="processes of each loop, run in turn (medians)")
    return parser


def _checked_args(parser, argv):
    """(the flags, the --against commit or None), every flag checked before anything is generated."""
    from ovgjax.checks import fail_unwritable
    from ovgjax.scene import PRESETS

    args = parser.parse_args(argv)
    given = [f for f, v in (("--against", args.against), ("--against-xla-flags", args.against_xla_flags),
                            ("--against-tree", args.against_tree)) if v is not None]  # fmt: skip
    if len(given) > 1:
        parser.error(f"{' and '.join(given)}: give one reference")
    if args.against_tree is not None and not (Path(args.against_tree) / "ovgjax" / "__init__.py").is_file():
        parser.error(
            f"--against-tree {args.against_tree}: no tree of ovgjax there "
            f"(no {Path(args.against_tree) / 'ovgjax' / '__init__.py'})"
        )
    if not 0.0 < args.decide_share <= 1.0:
        parser.error(f"--decide-share: must be in (0, 1], got {args.decide_share:g}")
    fail_unwritable(parser, "--out", args.out, folder=False)
    if args.preset not in PRESETS:
        parser.error(f"--preset {args.preset!r}: not one of {', '.join(sorted(PRESETS))}")
    against = None
    if args.against is not None:
        against = _revision(args.against)
        if not against:
            parser.error(f"--against {args.against!r}: not a commit of {ROOT}")
    return args, against


def _this_tree() -> str:
    """This tree's short commit, marked where tracked files have changes
    ("this tree" where there is no history, or no git)."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True)
    except OSError:
        return "this tree"
    return (head.stdout.strip() or "this tree") + ("+changes" if dirty.stdout.strip() else "")


def _run_loops(args, against: str | None, this: str, spec: dict, eps, houses):
    """Each loop's medians over ``args.rounds`` processes, this tree's and the
    reference's in turn: ({label: row}, the reference's label or None,
    the outputs' fields that differ or None without a reference)."""
    with tempfile.TemporaryDirectory(prefix="ovgjax-bench-loop-") as tmp:
        folder = Path(tmp)
        spec = {**spec, "episodes": str(folder / "episodes.pkl")}
        with open(spec["episodes"], "wb") as f:
            pickle.dump((eps, {s: houses[s] for s in {e.house_seed for e in eps}}), f)
        ref_label, tree, flags = None, None, None
        if against is not None:
            ref_label, tree = against[:7], folder / "against"
            subprocess.run(["git", "worktree", "add", "--detach", "-q", str(tree), against], cwd=ROOT, check=True)
        elif args.against_tree is not None:
            tree = Path(args.against_tree).resolve()
            ref_label = f"tree {tree.name}"
        elif args.against_xla_flags is not None:
            ref_label, tree, flags = f"{this}, XLA_FLAGS={args.against_xla_flags}", ROOT, args.against_xla_flags
        runs = {label: [] for label in (this, ref_label) if label is not None}
        try:
            for _ in range(args.rounds):
                runs[this].append(_run_commit("this", ROOT, spec, folder))
                if ref_label is not None:
                    runs[ref_label].append(_run_commit("against", tree, spec, folder, flags))
        finally:
            if against is not None:
                subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, check=False)
        differ = None if ref_label is None else _equal(folder / "this.npz", folder / "against.npz")
        return {label: _median_of_rounds(r) for label, r in runs.items()}, ref_label, differ


def main(argv: list[str] | None = None) -> dict:
    from ovgjax.bench import finish
    from ovgjax.benchmark import machine_info
    from ovgjax.scene import PRESETS, generate_split

    parser = _parser()
    args, against = _checked_args(parser, argv)
    episodes, houses, _ = generate_split(PRESETS[args.preset], args.split)
    order = _interleaved(episodes)
    if len(order) < args.batch:
        parser.error(f"--batch {args.batch}: the {args.preset} {args.split} split has {len(order)} episodes")
    spec = {
        "steps": args.steps,
        "repeats": args.repeats,
        "layers": args.layers,
        "width": args.width,
        "max_nodes": args.max_nodes,
        "decide_share": args.decide_share,
        "small_cameras": not args.full_cameras,
    }
    rows, ref_label, differ = _run_loops(args, against, _this_tree(), spec, order[: args.batch], houses)
    equal = None if differ is None else not differ
    text, sensor_text = _tables(rows, ref_label, args.batch)
    cams = "full" if args.full_cameras else "small"
    print(
        f"\n{args.preset} {args.split}, batch {args.batch}, {args.steps} steps, OVGNet {args.layers}x{args.width}, "
        f"decision slots {args.decide_share:g}, {cams} cameras; XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}"
        + (f", the medians of {args.rounds} processes each" if args.rounds > 1 else "")
    )
    print(text)
    print("\nthe physics step and the front camera alone, from the rollouts' final states:")
    print(sensor_text)
    if ref_label is not None:
        print("results equal bit for bit" if equal else f"results DIFFER in: {', '.join(differ)}")
    doc = {
        "benchmark": "loop",
        "machine": machine_info(),
        "config": spec | {"preset": args.preset, "split": args.split},
        "batch": args.batch,
        "results": rows,
        "against": against,
        "against_xla_flags": args.against_xla_flags,
        "against_tree": None if args.against_tree is None else str(Path(args.against_tree).resolve()),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "rounds": args.rounds,
        "equal": equal,
        "differ": differ,
        "table": text,
        "sensor_table": sensor_text,
    }
    finish(args.out, doc)
    return doc


_WORKER = (
    "import importlib.util, json, sys; from pathlib import Path; "
    "s = importlib.util.spec_from_file_location('ovgjax_loop_worker', sys.argv[1]); "
    "m = importlib.util.module_from_spec(s); s.loader.exec_module(m); "
    "Path(sys.argv[3]).write_text(json.dumps(m._worker(json.loads(sys.argv[2]))))"
)


if __name__ == "__main__":
    main()
