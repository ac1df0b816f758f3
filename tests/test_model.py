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
        edges=e,
        valid=valid,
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
        jnp.array([1.0, 2.0]), jnp.array([100.0, 0.0])
    )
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
    permuted = GraphBatch(
        batch.visual[:, perm],
        batch.psi[:, perm],
        batch.mu[:, perm],
        batch.edges[:, perm][:, :, perm],
        batch.valid[:, perm],
    )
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
        pad(batch.psi, ((0, 0), (0, 4), (0, 0))),
        pad(batch.mu, ((0, 0), (0, 4), (0, 0))),
        pad(batch.edges, ((0, 0), (0, 4), (0, 4))) + np.pad(np.ones((1, 4, 4), np.float32), ((0, 0), (6, 0), (6, 0))),
        pad(batch.valid, ((0, 0), (0, 4))),
    )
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


# The reference preset at the small widths of CFG (its own head width is 512).
REF = OVGNetConfig.reference(
    CFG.visual_dim,
    CFG.psi_dim,
    CFG.mu_dim,
    num_layers=CFG.num_layers,
    width=CFG.width,
    head_width=CFG.head_width,
    out_hidden=CFG.out_hidden,
    placeholders=CFG.placeholders,
)


def test_reference_variant_keeps_padding_and_permutation_and_its_weights_are_sigmoid_plus_i():
    from ovgjax.model.ovgnet import normalised_adjacency

    batch, _ = _batch(6, b=1, n=9, n_valid=(7,))
    params = init(jax.random.key(5), REF)
    assert len(params["head_more"]) == REF.num_layers and len(params["head_more"][0]) == 2
    assert len(params["out_more"]) == 2 and len(params["norm"]) == REF.num_layers
    out = np.asarray(apply(params, batch, REF))
    assert np.all(out[:, 7:] == 0) and np.all((out[:, :7] > 0) & (out[:, :7] < 1))
    perm = np.concatenate([np.random.default_rng(1).permutation(7), np.arange(7, 9)])
    permuted = GraphBatch(
        batch.visual[:, perm],
        batch.psi[:, perm],
        batch.mu[:, perm],
        batch.edges[:, perm][:, :, perm],
        batch.valid[:, perm],
    )
    np.testing.assert_allclose(np.asarray(apply(params, permuted, REF)), out[:, perm], rtol=1e-5, atol=1e-6)
    e, valid = batch.edges[0], batch.valid[0]
    real = (e > 0) & valid[:, None] & valid[None, :]
    want = np.where(real, 1.0 / (1.0 + np.exp(-1.0 / np.where(real, e, 1.0))), 0.0) + np.diag(valid.astype(float))
    np.testing.assert_allclose(np.asarray(normalised_adjacency(e, valid, "sigmoid_plus_i")), want, rtol=1e-6)


def test_dropout_only_with_a_key_and_it_rescales_what_it_keeps():
    batch, _ = _batch(7)
    params = init(jax.random.key(6), REF)
    a, b = (np.asarray(apply(params, batch, REF)) for _ in range(2))
    np.testing.assert_array_equal(a, b)  # inference: no dropout
    c = np.asarray(apply(params, batch, REF, key=jax.random.key(0)))
    d = np.asarray(apply(params, batch, REF, key=jax.random.key(1)))
    assert not np.allclose(c, a) and not np.allclose(c, d)
    assert np.all(c[~batch.valid] == 0)


def test_stop_neighbour_keeps_the_loss_and_drops_the_neighbour_gradient():
    batch, v = _batch(8)
    v_hat = jnp.asarray(np.random.default_rng(2).random(v.shape), jnp.float32)
    plain = lambda x: loss(x, v, batch.edges, batch.valid, 0.0, 1.0).total
    detached = lambda x: loss(x, v, batch.edges, batch.valid, 0.0, 1.0, stop_neighbour=True).total
    assert float(plain(v_hat)) == pytest.approx(float(detached(v_hat)), rel=1e-6)
    # With symmetric edges, the full gradient is twice the detached one.
    np.testing.assert_allclose(
        np.asarray(jax.grad(plain)(v_hat)), 2 * np.asarray(jax.grad(detached)(v_hat)), rtol=1e-5, atol=1e-7
    )


def test_bad_model_settings_are_refused():
    for bad in ({"norm": "batch"}, {"edge_weight": "mean"}, {"out_depth": 1}, {"dropout": 1.0}):
        with pytest.raises(ValueError, match="OVGNetConfig"):
            OVGNetConfig(**{**CFG.__dict__, **bad})


def _slots_rolled(batch, k):
    """The batch with every node's 12 placeholders (and psi) turned by k slots: the same
    graph seen from a start whose heading was 30 * k degrees off."""
    b, n = batch.valid.shape
    vis = np.roll(np.asarray(batch.visual).reshape(b, n, 12, -1), k, axis=2).reshape(b, n, -1)
    return batch._replace(visual=vis, psi=np.roll(np.asarray(batch.psi), k, axis=2))


def test_shared_slot_encoder_does_not_see_the_start_heading():
    batch, _ = _batch(4)
    vis = np.asarray(batch.visual).reshape(3, 10, 12, -1).copy()
    vis[:, :, 5:] = 0.0  # unobserved placeholders, as most are
    batch = batch._replace(visual=vis.reshape(3, 10, -1), psi=np.where(vis.any(-1), batch.psi, 0.0))
    slot = OVGNetConfig(**{**CFG.__dict__, "slot_width": 8})
    params = init(jax.random.key(2), slot)
    assert params["slot"]["w"].shape == (2, 8) and params["gcn"][0]["w"].shape == (16, CFG.width)
    out = np.asarray(apply(params, batch, slot))
    np.testing.assert_allclose(np.asarray(apply(params, _slots_rolled(batch, 4), slot)), out, atol=1e-6)
    flat = init(jax.random.key(2), CFG)
    assert not np.allclose(np.asarray(apply(flat, _slots_rolled(batch, 4), CFG)), np.asarray(apply(flat, batch, CFG)))
    # Without the visual input it reads psi alone, not which placeholders were seen.
    cs_only = OVGNetConfig(**{**slot.__dict__, "use_visual": False})
    p2 = init(jax.random.key(3), cs_only)
    base = np.asarray(apply(p2, batch, cs_only))
    moved = batch._replace(visual=np.where(np.asarray(batch.visual) != 0, 5.0, 0.0))
    np.testing.assert_allclose(np.asarray(apply(p2, moved, cs_only)), base, atol=1e-6)
    assert not np.allclose(np.asarray(apply(p2, batch._replace(psi=-np.asarray(batch.psi)), cs_only)), base)


@pytest.mark.parametrize("positions, ignored, read", [("distances", (0, 1), (3, 4)), ("xy", (3, 4), (0, 1))])
def test_positions_pick_the_geometry_the_model_reads(positions, ignored, read):
    batch, _ = _batch(5)
    cfg = OVGNetConfig(**{**CFG.__dict__, "positions": positions})
    params = init(jax.random.key(4), cfg)
    out = np.asarray(apply(params, batch, cfg))
    mu = np.asarray(batch.mu).copy()
    mu[..., list(ignored)] += 3.0
    np.testing.assert_allclose(np.asarray(apply(params, batch._replace(mu=mu), cfg)), out, atol=1e-6)
    mu = np.asarray(batch.mu).copy()
    mu[..., list(read)] += 3.0
    assert not np.allclose(np.asarray(apply(params, batch._replace(mu=mu), cfg)), out)


def test_rank_loss_is_the_listwise_cross_entropy_over_candidates():
    from ovgjax.model import rank_loss

    rng = np.random.default_rng(6)
    v, v_hat = rng.random((4, 9)).astype(np.float32), rng.random((4, 9)).astype(np.float32)
    cand = rng.random((4, 9)) < 0.6
    cand[3] = False
    cand[3, 0] = True  # one candidate: nothing to rank
    t = 0.05
    per = []
    for g in range(3):
        c = cand[g]
        p = np.exp(v[g, c] / t - (v[g, c] / t).max())
        p /= p.sum()
        logq = v_hat[g, c] / t - np.log(np.exp(v_hat[g, c] / t).sum())
        per.append(-(p * logq).sum())
    got = float(rank_loss(jnp.asarray(v_hat), jnp.asarray(v), jnp.asarray(cand), t))
    np.testing.assert_allclose(got, np.mean(per), rtol=1e-4)
    # The order that matches the truth scores lower than the reverse.
    assert float(rank_loss(jnp.asarray(v), jnp.asarray(v), jnp.asarray(cand), t)) < float(
        rank_loss(jnp.asarray(-v), jnp.asarray(v), jnp.asarray(cand), t)
    )
    assert float(rank_loss(jnp.asarray(v), jnp.asarray(v), jnp.zeros((4, 9), bool), t)) == 0.0


def test_the_reference_preset_is_the_reference_codes_model_and_refuses_a_clashing_field():
    from types import SimpleNamespace

    from ovgjax.train.trainer import model_config

    store, table = SimpleNamespace(feat_idx=np.zeros((1, 4, 12), np.int32)), SimpleNamespace(dim=8)
    ref = model_config(store, table, 3, 64, reference=True, use_visual=False)
    want = {"residual": True, "norm": "layer", "head_depth": 3, "head_width": 512, "out_depth": 4, "dropout": 0.5}
    assert {k: getattr(ref, k) for k in want} == want and ref.edge_weight == "sigmoid_plus_i"
    assert (ref.num_layers, ref.width, ref.visual_dim, ref.placeholders, ref.use_visual) == (3, 64, 96, 12, False)
    plain = model_config(store, table, 3, 64)
    assert (plain.residual, plain.norm, plain.head_depth, plain.dropout) == (False, "none", 1, 0.0)
    with pytest.raises(ValueError, match="sets dropout itself"):
        model_config(store, table, 3, 64, reference=True, dropout=0.1)
