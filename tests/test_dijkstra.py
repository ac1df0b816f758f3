"""Dijkstra kernel against scipy.sparse.csgraph, plus invariants."""

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ovgjax.kernels import dijkstra, first_hop, shortest_path
from ovgjax.testing import random_graph, scipy_dijkstra

REL_TOL = 1e-5


def _path_cost(weights, path):
    nodes = path[path >= 0]
    return float(sum(weights[a, b] for a, b in zip(nodes[:-1], nodes[1:])))


@pytest.mark.parametrize(
    "n,n_valid,density,seed",
    [(16, 16, 0.3, 0), (32, 20, 0.15, 1), (64, 50, 0.05, 2), (128, 128, 0.03, 3), (128, 90, 0.02, 4), (8, 1, 0.5, 5)],
)
def test_matches_scipy(n, n_valid, density, seed):
    w, valid = random_graph(n, n_valid, density, seed)
    for source in (0, n_valid - 1):
        dist, pred = dijkstra(w, valid, source)
        dist, pred = np.asarray(dist), np.asarray(pred)
        ref = scipy_dijkstra(w, valid, source)
        np.testing.assert_array_equal(np.isfinite(dist), np.isfinite(ref))
        fin = np.isfinite(ref)
        np.testing.assert_allclose(dist[fin], ref[fin], rtol=REL_TOL, atol=1e-6)
        assert np.all(pred[~fin] == -1)
        assert pred[source] == source
        for target in np.flatnonzero(fin):
            path = np.asarray(shortest_path(pred, target, n))
            assert path[0] == source and path[path >= 0][-1] == target
            np.testing.assert_allclose(_path_cost(w, path), ref[target], rtol=REL_TOL, atol=1e-6)


def test_disconnected_and_padding():
    inf = np.inf
    w = np.full((6, 6), inf, np.float32)
    w[0, 1] = 1.0
    w[1, 2] = 0.0  # zero-length edges are real
    w[3, 4] = 1.0  # another component
    w[2, 5] = 0.5  # into a padding node
    w[5, 3] = 0.1  # padding must not act as a bridge
    valid = np.array([1, 1, 1, 1, 1, 0], bool)
    dist, pred = map(np.asarray, dijkstra(w, valid, 0))
    np.testing.assert_array_equal(dist, [0, 1, 1, inf, inf, inf])
    np.testing.assert_array_equal(pred, [0, 0, 1, -1, -1, -1])
    np.testing.assert_array_equal(np.asarray(shortest_path(pred, 2, 4)), [0, 1, 2, -1])
    np.testing.assert_array_equal(np.asarray(shortest_path(pred, 3, 4)), [-1] * 4)
    np.testing.assert_array_equal(np.asarray(shortest_path(pred, 0, 4)), [0, -1, -1, -1])
    # A path longer than max_len is not truncated silently.
    np.testing.assert_array_equal(np.asarray(shortest_path(pred, 2, 2)), [-1, -1])
    assert int(first_hop(pred, 2)) == 1
    assert int(first_hop(pred, 1)) == 1
    assert int(first_hop(pred, 0)) == 0
    assert int(first_hop(pred, 4)) == -1
    # An invalid source reaches nothing.
    dist, pred = map(np.asarray, dijkstra(w, valid, 5))
    assert np.all(np.isinf(dist)) and np.all(pred == -1)


def test_vmap_batch_equals_single():
    graphs = [random_graph(32, 24, 0.1, s) for s in range(6)]
    ws = np.stack([g[0] for g in graphs])
    vs = np.stack([g[1] for g in graphs])
    srcs = np.arange(6, dtype=np.int32)
    dist_b, pred_b = jax.vmap(dijkstra)(ws, vs, srcs)
    hops = jax.vmap(first_hop)(pred_b, np.full(6, 20, np.int32))
    for i in range(6):
        d, p = dijkstra(ws[i], vs[i], srcs[i])
        np.testing.assert_array_equal(np.asarray(dist_b[i]), np.asarray(d))
        np.testing.assert_array_equal(np.asarray(pred_b[i]), np.asarray(p))
        assert int(hops[i]) == int(first_hop(p, 20))


def test_no_recompile_for_same_shapes():
    w, v = random_graph(16, 12, 0.3, 0)
    dijkstra(w, v, 0)
    before = dijkstra._cache_size()
    for s in range(1, 4):
        w, v = random_graph(16, 10, 0.3, s)
        dijkstra(w, v, s)
    assert dijkstra._cache_size() == before


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 100_000), n_valid=st.integers(1, 24))
def test_triangle_inequality(seed, n_valid):
    w, valid = random_graph(24, n_valid, 0.2, seed)
    dist = np.asarray(dijkstra(w, valid, 0)[0])
    real = valid[:, None] & valid[None, :] & np.isfinite(w)
    u, v = np.nonzero(real & np.isfinite(dist)[:, None])
    assert np.all(dist[v] <= dist[u] + w[u, v] + 1e-5)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 100_000), n_valid=st.integers(1, 20), pad=st.integers(1, 12))
def test_padding_never_changes_real_nodes(seed, n_valid, pad):
    w, valid = random_graph(n_valid, n_valid, 0.25, seed)
    big = np.random.default_rng(seed).random((n_valid + pad,) * 2).astype(np.float32)
    big[:n_valid, :n_valid] = w
    valid_big = np.r_[valid, np.zeros(pad, bool)]
    d0, p0 = dijkstra(w, valid, 0)
    d1, p1 = dijkstra(big, valid_big, 0)
    np.testing.assert_array_equal(np.asarray(d1)[:n_valid], np.asarray(d0))
    np.testing.assert_array_equal(np.asarray(p1)[:n_valid], np.asarray(p0))
    assert np.all(np.isinf(np.asarray(d1)[n_valid:]))
