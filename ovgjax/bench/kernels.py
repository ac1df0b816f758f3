"""``ovgjax bench kernels``: batched FMM and Dijkstra against scikit-fmm and scipy.

At the sizes ovgjax uses them: local maps (48x48, 64x64 at 5 cm) and
whole-house grids (400x400) for FMM; OVGs of 128 and 256 nodes for Dijkstra;
batches of 1, 64 and 256. The JAX kernels run as one ``jit(vmap(...))`` over
the batch; the references are called in a Python loop, as a user without
ovgjax would. Each timing is a median over repeats after compilation. Prints
a Markdown table and writes JSON.

    ovgjax bench kernels [--quick] [--out results/bench/kernels.json]
"""

from __future__ import annotations

import functools
import sys

import jax
import numpy as np

from ovgjax.bench import bench_parser, finish
from ovgjax.benchmark import machine_info, markdown_table, time_call, write_json
from ovgjax.checks import fail_unwritable
from ovgjax.config import GRID
from ovgjax.kernels import dijkstra, fmm_distance
from ovgjax.testing import (
    geometric_graph,
    random_obstacles,
    rooms_grid,
    scipy_dijkstra,
    skfmm_distance,
)

CELL = GRID.cell_size_m


def _fmm_problems(kind: str, side: int, batch: int) -> tuple[np.ndarray, np.ndarray]:
    """A batch of (free, sources): local maps or whole houses, goal at one cell."""
    frees, srcs = [], []
    for i in range(batch):
        if kind == "local":
            free = random_obstacles((side, side), 0.15, seed=i)
        else:
            free = rooms_grid(side, 8, seed=i)
        src = np.zeros_like(free)
        rng = np.random.default_rng(1000 + i)
        cells = np.argwhere(free)
        src[tuple(cells[rng.integers(len(cells))])] = True
        frees.append(free)
        srcs.append(src)
    return np.stack(frees), np.stack(srcs)


def _have_skfmm() -> bool:
    try:
        import skfmm  # noqa: F401
    except ImportError:
        return False
    return True


def _fmm_reference(num_iters: int):
    """(name, batched solver) used as the reference of the FMM rows.

    scikit-fmm where it is installed; otherwise (a GPU machine without its
    wheel) ovgjax's own kernel on the host CPU backend, which the test suite
    checks against scikit-fmm.
    """
    if _have_skfmm():
        return (
            "scikit-fmm distance(order=1), Python loop",
            lambda free, src: [skfmm_distance(free[i], src[i], CELL) for i in range(len(free))],
        )
    cpu = jax.devices("cpu")[0]
    solve = jax.jit(jax.vmap(functools.partial(fmm_distance, cell_size=CELL, num_iters=num_iters)))

    def run(free, src):
        with jax.default_device(cpu):
            return np.asarray(solve(jax.device_put(free, cpu), jax.device_put(src, cpu))[0])

    return "ovgjax fmm_distance on the host CPU backend (no scikit-fmm here)", run


def bench_fmm(kind: str, side: int, batch: int, repeats: int, budget_s: float) -> dict:
    free, src = _fmm_problems(kind, side, batch)
    # The budget covers the longest path the batch needs (module doc of
    # ovgjax.kernels.fmm); the loop ends early at convergence. Without
    # scikit-fmm the proven bound (free cells + 1) is a safe budget for the
    # reference pass, which is then checked for convergence.
    if _have_skfmm():
        ref = [skfmm_distance(free[i], src[i], CELL) for i in range(batch)]
    else:
        ref_name, ref_fn = _fmm_reference(int(free.reshape(batch, -1).sum(1).max()) + 1)
        ref = list(ref_fn(free, src))
    longest = max(np.max(r[np.isfinite(r)]) for r in ref) / CELL
    num_iters = int(1.5 * longest + 8)
    solve = jax.jit(jax.vmap(functools.partial(fmm_distance, cell_size=CELL, num_iters=num_iters)))
    free_d, src_d = jax.device_put(free), jax.device_put(src)
    dist, converged = solve(free_d, src_d)
    fin = [np.isfinite(r) for r in ref]
    err = max(
        float(np.max(np.abs(np.asarray(dist[i])[f] - r[f]) / np.maximum(r[f], CELL)))
        for i, (r, f) in enumerate(zip(ref, fin))
    )
    t_jax = time_call(lambda: solve(free_d, src_d), repeats, budget_s)
    ref_name, ref_fn = _fmm_reference(num_iters)
    t_ref = time_call(lambda: ref_fn(free, src), repeats, budget_s, warmup=0 if _have_skfmm() else 1)
    return {
        "kernel": "fmm",
        "case": f"{kind} {side}x{side}",
        "batch": batch,
        "num_iters_budget": num_iters,
        "converged": float(np.mean(np.asarray(converged))),
        "max_rel_err": err,
        "jax": t_jax,
        "reference": ref_name,
        "ref": t_ref,
    }


def bench_dijkstra(n: int, batch: int, repeats: int, budget_s: float) -> dict:
    graphs = [geometric_graph(n, int(0.8 * n), seed=i) for i in range(batch)]
    w = np.stack([g[0] for g in graphs])
    valid = np.stack([g[1] for g in graphs])
    src = np.zeros(batch, np.int32)
    solve = jax.jit(jax.vmap(dijkstra))
    w_d, v_d, s_d = map(jax.device_put, (w, valid, src))
    dist = np.asarray(solve(w_d, v_d, s_d)[0])
    ref = [scipy_dijkstra(w[i], valid[i], 0) for i in range(batch)]
    err = 0.0
    for d, r in zip(dist, ref):
        f = np.isfinite(r)
        err = max(err, float(np.max(np.abs(d[f] - r[f]) / np.maximum(r[f], 1e-6))))
    t_jax = time_call(lambda: solve(w_d, v_d, s_d), repeats, budget_s)
    t_ref = time_call(
        lambda: [scipy_dijkstra(w[i], valid[i], 0) for i in range(batch)],
        repeats,
        budget_s,
        warmup=0,
    )
    return {
        "kernel": "dijkstra",
        "case": f"{n} nodes",
        "batch": batch,
        "converged": 1.0,
        "max_rel_err": err,
        "jax": t_jax,
        "reference": "scipy.sparse.csgraph.dijkstra, Python loop",
        "ref": t_ref,
    }


_HEAD = (
    "kernel",
    "case",
    "batch",
    "iter budget",
    "ovgjax ms",
    "reference ms",
    "ovgjax items/s",
    "reference items/s",
    "speed-up",
    "max rel err",
    "converged",
)


def _cases(batches, quick: bool) -> list[tuple]:
    """(kernel, kind, size, batch) of each case: local and whole-house FMM, Dijkstra on two graph sizes."""
    cases = []
    for b in [1, 64] if quick else batches:
        cases += [("fmm", "local", 48, b), ("fmm", "local", 64, b)]
        if not quick or b == 1:
            cases.append(("fmm", "house", 400, b))
        cases += [("dijkstra", None, 128, b), ("dijkstra", None, 256, b)]
    return cases


def _table_row(r: dict) -> list:
    jt, rt = r["jax"]["median_s"], r["ref"]["median_s"]
    return [
        r["kernel"],
        r["case"],
        r["batch"],
        r.get("num_iters_budget", "-"),
        1e3 * jt,
        1e3 * rt,
        r["batch"] / jt,
        r["batch"] / rt,
        rt / jt,
        r["max_rel_err"],
        f"{r['converged']:.0%}",
    ]


def main(argv: list[str] | None = None) -> dict:
    parser = bench_parser(
        "kernels",
        __doc__,
        "results/bench/kernels.json",
        repeats=(5, "timed runs per case (median)"),
        budget_s=(20.0, "stop repeating a case after this"),
        batches="1,64,256",
    )
    parser.add_argument("--quick", action="store_true", help="small set: batches 1 and 64, houses at batch 1")
    args = parser.parse_args(argv)
    fail_unwritable(parser, "--out", args.out, folder=False)
    cases = _cases(args.batches, args.quick)
    results = []
    for i, (kernel, kind, size, b) in enumerate(cases):
        label = f"{kernel} {kind or ''} {size} x batch {b}"
        print(f"[{i + 1}/{len(cases)}] {label}", file=sys.stderr, flush=True)
        if kernel == "fmm":
            results.append(bench_fmm(kind, size, b, args.repeats, args.budget_s))
        else:
            results.append(bench_dijkstra(size, b, args.repeats, args.budget_s))
        # Written after every case, so a run stopped at a time limit keeps what it measured.
        write_json(args.out, {"benchmark": "kernels", "partial": True, "results": results})
    table = markdown_table(_HEAD, [_table_row(r) for r in results])
    machine = machine_info()
    payload = {"benchmark": "kernels", "machine": machine, "results": results, "table": table}
    finish(
        args.out,
        payload,
        f"\nmachine: {machine['processor']}, {machine['cpu_count']} cores, "
        f"jax {machine['jax']} on {machine['backend']} ({', '.join(machine['devices'])})",
        table,
        *(f"reference: {name}" for name in sorted({r["reference"] for r in results})),
    )
    return payload


if __name__ == "__main__":
    main()
