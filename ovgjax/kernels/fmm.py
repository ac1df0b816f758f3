"""Geodesic distance on an occupancy grid: a fixed-iteration Eikonal solver.

The solver computes the same discrete solution as the first-order fast
marching method (scikit-fmm ``distance(order=1)`` with exact-zero seeds): the
unique fixed point of the Godunov upwind update

    max(u - a, 0)^2 + max(u - b, 0)^2 = h^2,

with ``a`` the smaller of the two horizontal neighbours, ``b`` the smaller of
the two vertical ones (blocked and out-of-grid neighbours count as +inf) and
``h`` the cell size. Instead of a priority queue, it applies the update to all
cells at once (Jacobi iteration) for at most a static number of iterations,
stopping early once an iteration changes nothing. It is branchless,
jit-compiles to one fused loop body and vmaps over a batch of grids. Starting
from +inf the iterates decrease monotonically to the fixed point and stop
changing exactly once it is reached, so ``converged`` (an iteration changed no
cell) is an exact test.

Choosing ``num_iters``: one iteration moves information by one cell, so the
budget must cover the *longest geodesic path in cells* from the sources, not
the side of the grid. In a maze that path can be many times the side. A safe
rule is ``num_iters >= 1.5 * max_finite_distance / cell_size + 8`` (the
solution's dependency chains are at most about sqrt(2) cells per cell of
distance, measured in ``tests/test_fmm.py``); when the longest distance is not
known in advance, use ``hop_budget(free)``, an upper bound from the number of
free cells, or :func:`fmm_distance_adaptive`, which doubles the budget on the
host until ``converged``.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

_INF = float("inf")
# Iterations between two convergence tests.
_CHECK_EVERY = 8


def _shift(u: jax.Array, axis: int, offset: int) -> jax.Array:
    """u shifted by ``offset`` (+1 or -1) cells along ``axis``; +inf enters.

    The result at index i holds u[i - offset] (the neighbour on the side the
    shift comes from).
    """
    n = u.shape[axis]
    pad = jnp.full_like(jax.lax.slice_in_dim(u, 0, 1, axis=axis), _INF)
    if offset > 0:
        body = jax.lax.slice_in_dim(u, 0, n - 1, axis=axis)
        return jnp.concatenate([pad, body], axis=axis)
    body = jax.lax.slice_in_dim(u, 1, n, axis=axis)
    return jnp.concatenate([body, pad], axis=axis)


def godunov_update(u: jax.Array, cell_size: jax.Array) -> jax.Array:
    """One Jacobi application of the first-order Godunov upwind update.

    Args:
      u: float32[H, W] current distances in metres; +inf at blocked cells (so
        they never act as neighbours) and where nothing has arrived yet.
      cell_size: scalar, metres per cell.

    Returns:
      float32[H, W]: the upwind solution at every cell from its neighbours'
      values in ``u`` (not yet combined with ``u`` itself, the sources or the
      free mask).
    """
    a = jnp.minimum(_shift(u, 1, 1), _shift(u, 1, -1))  # west / east
    b = jnp.minimum(_shift(u, 0, 1), _shift(u, 0, -1))  # north / south
    lo = jnp.minimum(a, b)
    hi = jnp.maximum(a, b)
    gap = hi - lo  # +inf (or nan when both are +inf) selects the 1-D branch
    use_2d = gap < cell_size
    safe_gap = jnp.where(use_2d, gap, 0.0)
    two_d = 0.5 * (lo + hi + jnp.sqrt(2.0 * cell_size**2 - safe_gap**2))
    return jnp.where(use_2d, two_d, lo + cell_size)


# A cell whose value is this many cells below the smallest value an
# iteration changed is final (``fmm_distance``'s ``watch``): the exact
# argument allows 0, the margin covers float rounding of the update, which
# can undercut it by an ulp or two an iteration.
_FINAL_MARGIN_CELLS = 0.05


@functools.partial(jax.jit, static_argnames=("num_iters",))
def fmm_distance(
    free: jax.Array,
    sources: jax.Array,
    cell_size: float | jax.Array,
    num_iters: int,
    watch: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Geodesic distance from ``sources`` through ``free`` cells.

    Args:
      free: bool[H, W], True where the agent may be (navigable).
      sources: bool[H, W], distance-zero cells. Sources on blocked cells are
        ignored.
      cell_size: scalar, metres per cell (may be traced).
      num_iters: static Jacobi iteration budget, rounded up to a multiple of
        8 (an upper bound: the loop ends early at the fixed point); see the
        module docstring for how to choose it.
      watch: optional bool[H, W], the cells whose distances the caller reads.
        The loop may then stop as soon as every watched cell holds its
        final value (below), before the rest of the grid has converged.

    Returns:
      dist: float32[H, W] geodesic distance in metres; +inf at blocked cells
        and at free cells the sources cannot reach. With ``watch``, exact at
        the watched cells (and every cell with a smaller value); elsewhere
        it may still be an upper bound.
      converged: bool[], True when an iteration within the budget changed no
        cell, i.e. ``dist`` is the exact discrete (first-order FMM) solution
        (with ``watch``: when the watched cells are final).

    When the values below a level are final: the upwind update of a cell
    reads only neighbours smaller than its result (the 2-D branch returns at
    least the larger of the two, the 1-D one the smaller plus a cell), so a
    value an iteration produces is never below the smallest value the
    iteration before changed. Values at or below that level can then no
    longer change: they are final.

    Vmap over a leading batch axis of ``free``/``sources`` (and ``cell_size``)
    to solve a batch of grids in one program.
    """
    free = jnp.asarray(free, bool)
    seeds = jnp.asarray(sources, bool) & free
    h = jnp.asarray(cell_size, jnp.float32)
    init = jnp.where(seeds, 0.0, _INF).astype(jnp.float32)

    def relax(u: jax.Array) -> jax.Array:
        new = jnp.minimum(u, godunov_update(u, h))
        return jnp.where(seeds, 0.0, jnp.where(free, new, _INF))

    # Test for a fixed point once per block of iterations: a reduction every
    # iteration breaks fusion and halves CPU throughput. Iterations past the
    # fixed point change nothing, so running up to a block too many is exact.
    block = min(_CHECK_EVERY, num_iters)
    num_blocks = -(-num_iters // block)

    def cond(carry):
        i, _, going = carry
        return (i < num_blocks) & going

    def body(carry):
        i, u, _ = carry
        u = jax.lax.fori_loop(0, block - 1, lambda _, v: relax(v), u)
        new = relax(u)
        changed = new != u
        if watch is None:
            return i + 1, new, jnp.any(changed)
        level = jnp.min(jnp.where(changed, new, _INF)) - _FINAL_MARGIN_CELLS * h
        final = ~(watch & free) | (new <= level)
        return i + 1, new, jnp.any(changed) & ~jnp.all(final)

    # The loop stops at the first block whose last iteration changes nothing
    # (under vmap: once every member has; finished members stay at their
    # fixed point), so a generous budget costs nothing past convergence.
    _, dist, going = jax.lax.while_loop(cond, body, (jnp.int32(0), init, jnp.array(True)))
    return dist, ~going


def hop_budget(free: np.ndarray) -> int:
    """A ``num_iters`` that always suffices: the number of free cells + 1.

    No dependency chain of the solution can visit a cell twice, so this bounds
    the longest one on any grid, maze or not. It is loose for open rooms; pass
    a tighter budget when the longest distance is known (module docstring).

    Args:
      free: bool[H, W] (or any shape) navigable mask, host array.
    """
    return int(np.count_nonzero(free)) + 1


def fmm_distance_adaptive(
    free: np.ndarray,
    sources: np.ndarray,
    cell_size: float,
    num_iters: int = 256,
    max_iters: int | None = None,
) -> tuple[np.ndarray, int]:
    """Host helper: :func:`fmm_distance` with a budget doubled until converged.

    Used where a field is computed once (oracle geodesics of a house) and the
    longest path is not known in advance. Each budget tried compiles once.

    Args:
      free, sources: bool[..., H, W] host arrays (a leading batch is solved
        with ``jax.vmap``).
      cell_size: metres per cell.
      num_iters: first budget tried.
      max_iters: give up above this (default :func:`hop_budget` of the grid).

    Returns:
      (dist float32[..., H, W] numpy array, budget that converged).

    Raises:
      RuntimeError: when ``max_iters`` does not suffice (cannot happen with
        the default, which is a proven bound).
    """
    free = np.asarray(free, bool)
    sources = np.asarray(sources, bool)
    if free.shape != sources.shape:
        raise ValueError(f"free {free.shape} and sources {sources.shape} differ in shape")
    per_grid = free.reshape(-1, *free.shape[-2:])
    limit = max_iters or max(hop_budget(g) for g in per_grid)
    budget = max(1, num_iters)
    while True:
        solve = functools.partial(fmm_distance, num_iters=budget)
        for _ in range(free.ndim - 2):
            solve = jax.vmap(solve, in_axes=(0, 0, None))
        dist, converged = solve(free, sources, cell_size)
        if bool(np.all(np.asarray(converged))):
            return np.asarray(dist), budget
        if budget >= limit:
            raise RuntimeError(
                f"FMM did not converge within {budget} iterations (limit {limit}) on a grid of shape {free.shape}"
            )
        budget = min(2 * budget, limit)
