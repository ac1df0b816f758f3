"""OVGNet and its loss: numpy reference, padding, gradients, equivariance, bf16."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ovgjax.model import GraphBatch, OVGNetConfig, apply, init, loss

CFG = OVGNetConfig(visual_dim=24, psi_dim=12, mu_dim=7, num_layers=3, width=32, head_width=16, out_hidden=16)


def _batch(seed, b=3, n=10, n_valid=(10, 7, 4)):
    rng = np.random.default_rng(seed)
    valid = np.zeros((b, n), bool)
    for i, k in enumerate(n_valid):
        valid[i, :k] = True
    e = rng.uniform(0.5, 2.0, (b, n, n)) * (rng.random((b, n, n)) < 0.3)
    e = np.triu(e, 1)
    e = (e + np.swapaxes(e, 1, 2)).astype(np.float32)
    return GraphBatch(
        visual=rng.normal(size=(b, n, CFG.visual_dim)).astype(np.float32),
        psi=rng.uniform(-1, 1, (b, n, CFG.psi_dim)).astype(np.float32),
        mu=rng.normal(size=(b, n, CFG.mu_dim)).astype(np.float32),
        edges=e, valid=valid,
    ), rng.random((b, n)).astype(np.float32)


def _numpy_loss(v_hat, v, edges, valid, alpha, beta):
    sq, n = 0.0, 0
    adj, m = 0.0, 0
    for g in range(v.shape[0]):
        idx = np.flatnonzero(valid[g])
        for i in idx:
            sq += (v_hat[g, i] - v[g, i]) ** 2
            n += 1
            for k in idx:
                if edges[g, i, k] > 0:
                    adj += ((v[g, i] - v[g, k]) - (v_hat[g, i] - v_hat[g, k])) ** 2
                    m += 1
    return alpha * sq / n + beta * adj / m


@pytest.mark.parametrize("seed", range(3))
def test_loss_equals_numpy_formula_and_ignores_padding(seed):
    batch, v = _batch(seed)
    rng = np.random.default_rng(seed + 10)
    v_hat = rng.random(v.shape).astype(np.float32)
    parts = loss(v_hat, v, batch.edges, batch.valid, 1.0, 100.0)
    ref = _numpy_loss(v_hat, v, batch.edges, batch.valid, 1.0, 100.0)
    np.testing.assert_allclose(float(parts.total), ref, rtol=1e-5)
    # Garbage on padding nodes (values and edges) changes nothing.
    v2, vh2, e2 = v.copy(), v_hat.copy(), batch.edges.copy()
    pad = ~batch.valid
    v2[pad], vh2[pad] = 7.0, -3.0
    e2[pad[:, :, None] | pad[:, None, :]] = 1.0
    np.testing.assert_allclose(float(loss(vh2, v2, e2, batch.valid, 1.0, 100.0).total), ref, rtol=1e-5)
    # alpha and beta are traced: vmap over a grid of them.
    totals = jax.vmap(lambda a, b: loss(v_hat, v, batch.edges, batch.valid, a, b).total)(
        jnp.array([1.0, 2.0]), jnp.array([100.0, 0.0]))
    np.testing.assert_allclose(np.asarray(totals), [ref, 2 * float(parts.l2)], rtol=1e-5)


def test_output_masked_and_gradients_finite_with_none_into_padding():
    batch, v = _batch(1)
    params = init(jax.random.key(0), CFG)
    out = np.asarray(apply(params, batch, CFG))
    assert np.all(out[~batch.valid] == 0) and np.all((out[batch.valid] > 0) & (out[batch.valid] < 1))

    def objective(p, visual):
        vh = apply(p, batch._replace(visual=visual), CFG)
        return loss(vh, v, batch.edges, batch.valid).total

    g_params, g_visual = jax.grad(objective, argnums=(0, 1))(params, jnp.asarray(batch.visual))
    leaves = jax.tree_util.tree_leaves(g_params)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in leaves)
    assert any(np.any(np.asarray(x) != 0) for x in leaves)
    assert np.all(np.asarray(g_visual)[~batch.valid] == 0)
    assert np.any(np.asarray(g_visual)[batch.valid] != 0)


def test_permutation_equivariance():
    batch, _ = _batch(2, b=1, n=9, n_valid=(9,))
    params = init(jax.random.key(1), CFG)
    perm = np.random.default_rng(0).permutation(9)
    permuted = GraphBatch(batch.visual[:, perm], batch.psi[:, perm], batch.mu[:, perm],
                          batch.edges[:, perm][:, :, perm], batch.valid[:, perm])
    out = np.asarray(apply(params, batch, CFG))
    out_p = np.asarray(apply(params, permuted, CFG))
    np.testing.assert_allclose(out_p, out[:, perm], rtol=1e-5, atol=1e-6)


def test_padding_does_not_change_real_outputs():
    batch, _ = _batch(3, b=1, n=6, n_valid=(6,))
    params = init(jax.random.key(2), CFG)
    out = np.asarray(apply(params, batch, CFG))
    pad = lambda x, axes: np.pad(x, axes, constant_values=0)
    rng = np.random.default_rng(5)
    big = GraphBatch(
        np.concatenate([batch.visual, rng.normal(size=(1, 4, CFG.visual_dim)).astype(np.float32)], 1),
        pad(batch.psi, ((0, 0), (0, 4), (0, 0))), pad(batch.mu, ((0, 0), (0, 4), (0, 0))),
        pad(batch.edges, ((0, 0), (0, 4), (0, 4))) + np.pad(np.ones((1, 4, 4), np.float32), ((0, 0), (6, 0), (6, 0))),
        pad(batch.valid, ((0, 0), (0, 4))))
    out_big = np.asarray(apply(params, big, CFG))
    np.testing.assert_allclose(out_big[:, :6], out, rtol=1e-5, atol=1e-6)
    assert np.all(out_big[:, 6:] == 0)


def test_bfloat16_compute_tracks_float32():
    batch, _ = _batch(4)
    params = init(jax.random.key(3), CFG)
    f32 = np.asarray(apply(params, batch, CFG))
    bf16 = np.asarray(apply(params, batch, OVGNetConfig(**{**CFG.__dict__, "compute_dtype": "bfloat16"})))
    assert bf16.dtype == np.float32
    np.testing.assert_allclose(bf16, f32, atol=0.03)


def test_ablation_switches_zero_their_inputs():
    batch, _ = _batch(5)
    params = init(jax.random.key(4), CFG)
    no_cs = OVGNetConfig(**{**CFG.__dict__, "use_commonsense": False})
    a = np.asarray(apply(params, batch, no_cs))
    b = np.asarray(apply(params, batch._replace(psi=np.zeros_like(batch.psi)), CFG))
    np.testing.assert_allclose(a, b, rtol=1e-6)
