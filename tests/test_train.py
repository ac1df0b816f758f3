"""Collection through the rollout, snapshot storage, training, sweeps, metrics."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ovgjax.dataset import fitted_collector, naive_snapshot_bytes, nbytes, snapshot_batch, to_device
from ovgjax.model import OVGNetConfig
from ovgjax.ovg import OVGSpec
from ovgjax.perception import goal_tables, text_table
from ovgjax.scene import PRESETS, generate_split
from ovgjax.sim import CameraSpec, SimConfig
from ovgjax.train import Hyper, TrainConfig, init_state, make_train_chunk, ovgnet_metrics, random_nrs, summarise

SIM = SimConfig(camera=CameraSpec(width=32, height=24), panorama_view=CameraSpec(width=8, height=12, hfov_deg=30.0))
TABLE = text_table()
GOALS = goal_tables(TABLE)
SPEC = OVGSpec(max_nodes=32, feat_dim=TABLE.dim)


@pytest.fixture(scope="module")
def stores():
    """Snapshots of the tiny preset's 3 training and 2 validation houses, by one
    compiled collection rollout."""
    train, houses, _ = generate_split(PRESETS["tiny"], "train")
    val, val_houses, _ = generate_split(PRESETS["tiny"], "val")
    houses.update(val_houses)
    run = fitted_collector(train + val, houses, TABLE, SIM, SPEC, max_steps=48, batch=24)
    return {"train": run(train, houses)[0], "val": run(val, houses)[0]}


def _cfg(steps, **model):
    m = OVGNetConfig(
        visual_dim=12 * TABLE.dim,
        psi_dim=12,
        mu_dim=3 + TABLE.dim,
        num_layers=2,
        width=64,
        head_width=32,
        out_hidden=32,
        **model,
    )
    return TrainConfig(model=m, batch_size=32, total_steps=steps)


def test_store_derives_snapshots_and_is_compact(stores):
    s = stores["train"]
    assert s.snapshots.shape[0] >= s.pos.shape[0]  # at least the start of every trajectory
    snap = snapshot_batch(to_device(s), jnp.arange(s.snapshots.shape[0]), GOALS)
    batch, labels = snap.graphs, snap.labels
    valid = np.asarray(batch.valid)
    # A snapshot holds only what existed at its step: nodes, edges, placeholders.
    for k in range(0, s.snapshots.shape[0], 7):
        tr, t, _ = s.snapshots[k]
        np.testing.assert_array_equal(valid[k], (s.node_time[tr] >= 0) & (s.node_time[tr] <= t))
        e = np.asarray(batch.edges)[k]
        assert np.all(e[(s.edge_time[tr] > t)] == 0)
        assert np.all((e > 0) <= (valid[k][:, None] & valid[k][None, :]))
    assert np.all(np.asarray(labels)[~valid] == 0) and np.all(np.asarray(labels) <= 1)
    per_snapshot = nbytes(s) / s.snapshots.shape[0]
    assert per_snapshot < naive_snapshot_bytes(s)


def test_sweep_member_equals_the_configuration_alone(stores):
    train = to_device(stores["train"])
    cfg = _cfg(40)
    hypers = Hyper(jnp.array([1e-3, 3e-3]), jnp.array([1e-4, 0.0]), jnp.array([1.0, 1.0]), jnp.array([100.0, 10.0]))
    keys = jax.random.split(jax.random.key(5), 2)
    states = jax.vmap(lambda k, h: init_state(k, cfg, h))(keys, hypers)
    chunk = make_train_chunk(cfg, GOALS, 20)
    swept, _ = jax.jit(jax.vmap(chunk, in_axes=(0, 0, None)))(states, hypers, train)
    h1 = jax.tree_util.tree_map(lambda x: x[1], hypers)
    alone, _ = jax.jit(chunk)(init_state(keys[1], cfg, h1), h1, train)
    for a, b in zip(jax.tree_util.tree_leaves(swept.params), jax.tree_util.tree_leaves(alone.params)):
        np.testing.assert_allclose(np.asarray(a)[1], np.asarray(b), rtol=2e-4, atol=2e-6)


def test_tiny_training_beats_a_constant_and_a_random_choice_on_unseen_houses(stores, tmp_path):
    from ovgjax.train.loop import fit

    hyper = Hyper.default()._replace(learning_rate=jnp.float32(3e-4))  # the paper's alpha = 1, beta = 100
    _, summary = fit(
        _cfg(200),
        hyper,
        to_device(stores["train"]),
        GOALS,
        tmp_path,
        chunk_steps=100,
        val_store=to_device(stores["val"]),
        quiet=True,
    )
    val = summary["val"]
    assert val["snapshots"] > 20
    # Baselines on the same validation snapshots: the constant fitted to the
    # training values, and a random pick among the candidates.
    assert val["loss"] < val["const_loss"], val
    assert val["nrs"] > val["random_nrs"], val
    # That constant is the training values' mean, and its loss the paper's loss evaluated directly.
    from ovgjax.model.ovgnet import loss

    def all_of(store):
        return snapshot_batch(to_device(store), jnp.arange(store.snapshots.shape[0]), GOALS)

    # Both are over the labelled nodes (nodes whose value fell back to 0 are left out).
    ts = all_of(stores["train"])
    c = float(jnp.sum(jnp.where(ts.known, ts.labels, 0)) / ts.known.sum())
    assert val["constant"] == pytest.approx(c, rel=1e-5)
    vs = all_of(stores["val"])
    direct = loss(jnp.full_like(vs.labels, c), vs.labels, vs.graphs.edges, vs.known, 1.0, 100.0).total
    assert val["const_loss"] == pytest.approx(float(direct), rel=1e-4)
    # The feature-free rules were scored on the same snapshots.
    assert set(val["rules"]) == {"random", "newest", "farthest", "nearest", "least_observed"}
    assert val["best_rule_nrs"] == max(r["nrs"] for r in val["rules"].values())
    assert all(r["snapshots"] == val["snapshots"] for r in val["rules"].values())


def test_non_finite_step_keeps_the_state(stores):
    train = to_device(stores["train"])
    cfg = _cfg(10)
    bad = Hyper.default()._replace(learning_rate=jnp.float32(jnp.nan))
    state = init_state(jax.random.key(1), cfg, Hyper.default())
    new, m = jax.jit(make_train_chunk(cfg, GOALS, 3))(state, bad, train)
    # NaN updates are rejected: parameters stay, the step says so.
    assert not np.any(np.asarray(m.finite))
    for a, b in zip(jax.tree_util.tree_leaves(new.params), jax.tree_util.tree_leaves(state.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_ovgnet_metrics_on_a_constructed_snapshot():
    from ovgjax.model import GraphBatch

    # Nodes 0 (visited), 1-3 candidates with true values 0.2, 0.9, 0.5.
    v = jnp.array([[0.1, 0.2, 0.9, 0.5]])
    edges = jnp.zeros((1, 4, 4)).at[0, 0, 1:].set(1.0).at[0, 1:, 0].set(1.0)
    mu = jnp.zeros((1, 4, 3)).at[0, 0, 2].set(1.0).at[0, :, 0].set(jnp.array([0.0, 1.0, 2.0, 3.0]))
    batch = GraphBatch(jnp.zeros((1, 4, 1)), jnp.zeros((1, 4, 1)), mu, edges, jnp.ones((1, 4), bool))
    # The model prefers node 3 (oracle rank 2 of 3): NRS = 1 - 1/3; MDT = |x3 - x2| = 1.
    v_hat = jnp.array([[0.0, 0.1, 0.3, 0.8]])
    m = summarise(ovgnet_metrics(v_hat, v, batch))
    assert abs(m["nrs"] - (1 - 1 / 3)) < 1e-6 and abs(m["mdt_m"] - 1.0) < 1e-6
    # Edge signs: v0 - vk < 0 for all k; predictions agree on all 3 (both directions): ESA = 1.
    assert m["esa"] == 1.0
    # A uniformly random choice ranks 1, 2, 3 equally often: expected NRS = 1 - 1/3.
    assert abs(float(random_nrs(batch, v)[0]) - (1 - 1 / 3)) < 1e-6


def test_resumed_run_equals_uninterrupted_and_nan_keeps_last_checkpoint(stores, tmp_path):
    from ovgjax.train.loop import CHECKPOINT, fit, load_checkpoint

    train = to_device(stores["train"])
    cfg = _cfg(30)
    hyper = Hyper.default()
    full, _ = fit(cfg, hyper, train, GOALS, tmp_path / "full", chunk_steps=10, quiet=True)
    # The same run interrupted after two chunks, then started again on its folder.
    _, paused = fit(cfg, hyper, train, GOALS, tmp_path / "resumed", chunk_steps=10, quiet=True, max_chunks=2)
    assert paused["stopped"] == "paused" and paused["step"] == 20
    resumed, summary = fit(cfg, hyper, train, GOALS, tmp_path / "resumed", chunk_steps=10, quiet=True)
    assert int(resumed.step) == 30 and summary["stopped"] == "finished"
    for a, b in zip(jax.tree_util.tree_leaves(full.params), jax.tree_util.tree_leaves(resumed.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    lines = (tmp_path / "resumed" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["step"] for x in lines] == [10, 20, 30]
    # A NaN learning rate: the run stops, the checkpoint on disk is the last good one.
    before = load_checkpoint(tmp_path / "full" / CHECKPOINT, full)
    longer = TrainConfig(model=cfg.model, batch_size=cfg.batch_size, total_steps=50)
    state, summary = fit(
        longer,
        hyper._replace(learning_rate=jnp.float32(jnp.nan)),
        train,
        GOALS,
        tmp_path / "full",
        chunk_steps=10,
        quiet=True,
    )
    assert "non-finite" in summary["stopped"] and int(state.step) == 30
    after = load_checkpoint(tmp_path / "full" / CHECKPOINT, full)
    for a, b in zip(jax.tree_util.tree_leaves(before.params), jax.tree_util.tree_leaves(after.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_store_round_trips_on_disk_and_names_a_damaged_shard(stores, tmp_path):
    from ovgjax.dataset.storage import load_store, save_store

    s = stores["train"]
    manifest = save_store(tmp_path / "train", [s], {"note": "test"})
    assert manifest["snapshots"] == s.snapshots.shape[0] and manifest["bytes_on_disk"] > 0
    loaded, m2 = load_store(tmp_path / "train")
    for a, b in zip(loaded, s):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert m2["config"] == {"note": "test"}
    shard = tmp_path / "train" / manifest["shards"][0]["file"]
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="checksum mismatch"):
        load_store(tmp_path / "train")
    with pytest.raises(ValueError, match="manifest"):
        load_store(tmp_path / "nowhere")


def test_seeds_side_by_side_equal_each_seed_alone(stores, tmp_path):
    from ovgjax.train.loop import fit

    train = to_device(stores["train"])
    cfg, hyper = _cfg(20), Hyper.default()
    both, summary = fit(cfg, hyper, train, GOALS, tmp_path / "both", chunk_steps=10, seed=[3, 4], quiet=True)
    alone, _ = fit(cfg, hyper, train, GOALS, tmp_path / "alone", chunk_steps=10, seed=4, quiet=True)
    # Seed 4 in the vmapped pair starts from, and draws, what it does alone.
    for a, b in zip(jax.tree_util.tree_leaves(both.params), jax.tree_util.tree_leaves(alone.params)):
        np.testing.assert_allclose(np.asarray(a)[1], np.asarray(b), rtol=2e-4, atol=2e-6)
    first = jax.tree_util.tree_leaves(both.params)[0]
    assert not np.allclose(np.asarray(first)[0], np.asarray(first)[1])  # seed 3 is a model of its own
    assert summary["stopped"] == "finished" and [r["seed"] for r in summary["runs"]] == [3, 4]
    for s in (3, 4):
        lines = (tmp_path / "both" / f"seed-{s}" / "metrics.jsonl").read_text().splitlines()
        assert [json.loads(x)["step"] for x in lines] == [10, 20]
    with pytest.raises(ValueError, match="distinct"):
        fit(cfg, hyper, train, GOALS, tmp_path / "bad", chunk_steps=10, seed=[1, 1], quiet=True)
