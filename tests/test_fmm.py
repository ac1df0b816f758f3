"""FMM kernel against scikit-fmm, plus invariants and a recompilation check."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ovgjax.kernels import fmm_distance, fmm_distance_adaptive, hop_budget
from ovgjax.testing import maze, random_obstacles, rooms_grid, skfmm_distance

CELL = 0.05
REL_TOL = 1e-4  # float32 against scikit-fmm's float64, wherever both are finite


def _seed_cell(free, seed):
    rng = np.random.default_rng(seed)
    cells = np.argwhere(free)
    src = np.zeros_like(free)
    for r, c in cells[rng.choice(len(cells), size=3, replace=False)]:
        src[r, c] = True
    return src


def _assert_matches_reference(free, src, dist):
    ref = skfmm_distance(free, src, CELL)
    np.testing.assert_array_equal(np.isfinite(dist), np.isfinite(ref))
    fin = np.isfinite(ref)
    rel = np.abs(dist[fin] - ref[fin]) / np.maximum(ref[fin], CELL)
    assert rel.max() <= REL_TOL, f"max relative error {rel.max():.2e}"


@pytest.mark.parametrize("seed", range(4))
def test_random_obstacles_match_skfmm(seed):
    free = random_obstacles((64, 80), density=0.35, seed=seed)
    src = _seed_cell(free, seed)
    dist, converged = fmm_distance(free, src, CELL, 400)
    assert bool(converged)
    _assert_matches_reference(free, src, np.asarray(dist))


@pytest.mark.parametrize("seed", range(2))
def test_maze_matches_skfmm_with_budget_beyond_side(seed):
    free = maze(12, 2, seed)  # 50 x 50 grid, geodesics of several hundred cells
    src = np.zeros_like(free)
    src[2, 2] = True
    ref = skfmm_distance(free, src, CELL)
    longest_cells = np.max(ref[np.isfinite(ref)]) / CELL
    assert longest_cells > 4 * free.shape[0]  # the budget must exceed the side
    dist, budget = fmm_distance_adaptive(free, src, CELL, num_iters=64)
    assert budget > free.shape[0]
    _assert_matches_reference(free, src, dist)
    # The documented rule of thumb suffices.
    rule = int(1.5 * longest_cells + 8)
    dist, converged = fmm_distance(free, src, CELL, rule)
    assert bool(converged)


def test_rooms_grid_matches_skfmm():
    free = rooms_grid(96, 5, seed=3)
    src = _seed_cell(free, 3)
    dist, budget = fmm_distance_adaptive(free, src, CELL)
    _assert_matches_reference(free, src, dist)


def test_small_budget_reports_not_converged():
    free = maze(6, 2, 0)
    src = np.zeros_like(free)
    src[2, 2] = True
    dist, converged = fmm_distance(free, src, CELL, 10)
    assert not bool(converged)
    # Cells the front has not reached yet are still +inf, never wrong-small.
    ref = skfmm_distance(free, src, CELL)
    fin = np.isfinite(np.asarray(dist))
    assert np.all(np.asarray(dist)[fin] >= ref[fin] - 1e-5)


def test_unreachable_and_blocked_are_inf():
    free = np.ones((20, 20), bool)
    free[:, 10] = False  # a wall splits the grid
    src = np.zeros_like(free)
    src[5, 2] = True
    src[5, 10] = True  # a source on a blocked cell is ignored
    dist, converged = fmm_distance(free, src, CELL, 100)
    dist = np.asarray(dist)
    assert bool(converged)
    assert np.all(np.isinf(dist[:, 10:]))
    assert np.all(np.isfinite(dist[:, :10]))
    assert dist[5, 2] == 0.0
    # Straight along a row the first-order solution is exact.
    np.testing.assert_allclose(dist[5, :10], np.abs(np.arange(10) - 2) * CELL, rtol=1e-6)


def test_vmap_batch_equals_single():
    frees = np.stack([random_obstacles((40, 40), 0.3, s) for s in range(5)])
    srcs = np.stack([_seed_cell(f, s) for s, f in enumerate(frees)])
    batched, conv = jax.vmap(fmm_distance, in_axes=(0, 0, None, None))(frees, srcs, CELL, 200)
    assert bool(jnp.all(conv))
    for f, s, d in zip(frees, srcs, batched):
        single, _ = fmm_distance(f, s, CELL, 200)
        np.testing.assert_array_equal(np.asarray(d), np.asarray(single))


def test_no_recompile_for_same_shapes():
    free = random_obstacles((32, 32), 0.2, 0)
    src = _seed_cell(free, 0)
    fmm_distance(free, src, CELL, 50)
    before = fmm_distance._cache_size()
    for seed in range(1, 4):
        f = random_obstacles((32, 32), 0.2, seed)
        fmm_distance(f, _seed_cell(f, seed), 0.1 * seed, 50)
    assert fmm_distance._cache_size() == before


def test_hop_budget_bounds_maze():
    free = maze(8, 1, 4)
    src = np.zeros_like(free)
    src[1, 1] = True
    _, converged = fmm_distance(free, src, CELL, hop_budget(free))
    assert bool(converged)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_neighbour_lipschitz(seed):
    """d(x) <= d(y) + h for free 4-neighbours (the discrete triangle inequality)."""
    free = random_obstacles((24, 24), 0.3, seed)
    src = _seed_cell(free, seed)
    d = np.asarray(fmm_distance(free, src, CELL, 300)[0])
    for axis in (0, 1):
        a = np.moveaxis(d, axis, 0)
        both = np.isfinite(a[1:]) & np.isfinite(a[:-1])
        assert np.all(np.abs(a[1:][both] - a[:-1][both]) <= CELL * (1 + 1e-5))
        # A free neighbour of a reached cell is reached.
        fr = np.moveaxis(free, axis, 0)
        pair = fr[1:] & fr[:-1]
        assert np.all(np.isfinite(a[1:])[pair] == np.isfinite(a[:-1])[pair])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), extra=st.integers(1, 40))
def test_obstacles_never_shrink_distances(seed, extra):
    free = random_obstacles((24, 24), 0.25, seed)
    src = _seed_cell(free, seed)
    rng = np.random.default_rng(seed + 1)
    more = free.copy()
    cells = np.argwhere(more & ~src)
    for r, c in cells[rng.choice(len(cells), size=min(extra, len(cells)), replace=False)]:
        more[r, c] = False
    d0 = np.asarray(fmm_distance(free, src, CELL, 600)[0])
    d1 = np.asarray(fmm_distance(more, src, CELL, 600)[0])
    assert np.all(d1[more] >= d0[more] - 1e-6)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), pad=st.integers(1, 6))
def test_blocked_padding_changes_nothing(seed, pad):
    free = random_obstacles((20, 20), 0.3, seed)
    src = _seed_cell(free, seed)
    d = np.asarray(fmm_distance(free, src, CELL, 300)[0])
    fp = np.pad(free, pad, constant_values=False)
    sp = np.pad(src, pad, constant_values=False)
    dp = np.asarray(fmm_distance(fp, sp, CELL, 300)[0])
    np.testing.assert_array_equal(dp[pad:-pad, pad:-pad], d)
    assert np.all(np.isinf(dp[:pad]))
