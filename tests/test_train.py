"""Collection through the rollout, snapshot storage, training, sweeps, metrics, and the README's
collect -> train -> eval example, whose store and model the other tests read."""

import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ovgjax.dataset import naive_snapshot_bytes, nbytes, snapshot_batch, to_device
from ovgjax.dataset.storage import load_store
from ovgjax.model import OVGNetConfig
from ovgjax.perception import goal_tables, text_table
from ovgjax.perception.features import MU_GEOMETRY
from ovgjax.train import (
    Hyper,
    TrainConfig,
    init_state,
    make_train_chunk,
    ovgnet_metrics,
    random_nrs,
    summarise,
    train_memory,
)

TABLE = text_table()
GOALS = goal_tables(TABLE)


# How the store of these tests is collected (the README's example collects it so): 12 episodes of the
# tiny preset's 3 training houses and 8 of its 2 validation houses, one batch a split (one compiled
# program for both), small cameras.
COLLECT = [
    "--preset",
    "tiny",
    "--small-cameras",
    "--max-nodes",
    "32",
    "--max-steps",
    "30",
    "--batch",
    "12",
    "--max-episodes",
    "12",
    "--max-val-episodes",
    "8",
    "--front-candidates-only",
]


@pytest.fixture(scope="module")
def readme_pipeline(readme_examples, tmp_path_factory):
    """The README's collect -> train -> eval example run as written, in a fresh
    folder: (its variables, what it printed, its results folder). Its store is
    the one these tests read (``collected``), its model the one they damage
    and resume (``trained``): the example costs no compile of its own."""
    import contextlib
    import io
    import os

    block = readme_examples[1]
    assert len(block.strip().splitlines()) <= 20
    folder, printed, scope = tmp_path_factory.mktemp("readme"), io.StringIO(), {}
    here = os.getcwd()
    os.chdir(folder)  # the example writes under results/python
    try:
        with contextlib.redirect_stdout(printed):
            exec(compile(block, "README.md", "exec"), scope)
    finally:
        os.chdir(here)
    return scope, printed.getvalue(), folder / "results" / "python"


@pytest.fixture(scope="module")
def collected(readme_pipeline):
    """The oracle's OVGs the README's example collects, with the settings of
    ``ovgjax generate ovgs --policy oracle`` + ``COLLECT`` (its report, and the
    folder it wrote): the store the training tests read and the first round
    of the DAgger test."""
    root = readme_pipeline[2] / "ovgs"
    return json.loads((root / "report.json").read_text()), root


@pytest.fixture(scope="module")
def stores(collected):
    return {split: load_store(collected[1] / split)[0] for split in ("train", "val")}


def _cfg(steps, **model):
    m = OVGNetConfig(
        visual_dim=12 * TABLE.dim,
        psi_dim=12,
        mu_dim=MU_GEOMETRY + TABLE.dim,
        num_layers=2,
        width=64,
        head_width=32,
        out_hidden=32,
        **model,
    )
    return TrainConfig(model=m, batch_size=32, total_steps=steps)


def test_the_oracles_graphs_grow_and_visited_nodes_carry_every_placeholder(collected, stores):
    """Every collected trajectory's final OVG has grown past its start node
    without filling up, and every visited node has all 12 placeholders
    observed (an arrival looks around)."""
    report, _ = collected
    s = stores["train"]
    assert report["splits"]["train"]["node_overflow"] == 0
    valid, visited = s.node_time >= 0, s.visit_time >= 0
    assert (valid.sum(1) >= 2).all() and (visited.sum(1) >= 1).all()
    assert (visited <= valid).all()
    assert (s.feat_idx[visited] >= 0).all() and s.feat_idx.shape[-1] == 12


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
    cfg = _cfg(20)
    hypers = Hyper(
        jnp.array([1e-3, 3e-3]), jnp.array([1e-4, 0.0]), jnp.array([1.0, 1.0]), jnp.array([100.0, 10.0]), jnp.zeros(2)
    )
    keys = jax.random.split(jax.random.key(5), 2)
    states = jax.vmap(lambda k, h: init_state(k, cfg, h))(keys, hypers)
    chunk = make_train_chunk(cfg, GOALS, 10)
    swept, _ = jax.jit(jax.vmap(chunk, in_axes=(0, 0, None)))(states, hypers, train)
    h0, h1 = (jax.tree_util.tree_map(lambda x, i=i: x[i], hypers) for i in (0, 1))
    alone = jax.jit(chunk)
    member = jax.tree_util.tree_leaves(jax.tree_util.tree_map(lambda x: np.asarray(x)[1], swept.params))
    by_h1, by_h0 = (jax.tree_util.tree_leaves(alone(init_state(keys[1], cfg, h), h, train)[0].params) for h in (h1, h0))
    # Another XLA program, so floats agree to rounding, which Adam's normalised steps carry
    # into the parameters whose gradients are near zero (a few of them 5e-6 apart after 10 steps).
    for a, b in zip(member, by_h1):
        np.testing.assert_allclose(a, np.asarray(b), rtol=2e-4, atol=1e-5)
    # The same start under the other member's hyperparameters ends far from it.
    assert max(float(np.abs(a - np.asarray(b)).max()) for a, b in zip(member, by_h0)) > 1e-3


def test_tiny_training_beats_a_constant_and_a_random_choice_on_unseen_houses(stores, tmp_path):
    from ovgjax.train import RunConfig, fit

    hyper = Hyper.default()._replace(learning_rate=jnp.float32(3e-4))  # the paper's alpha = 1, beta = 100
    _, summary = fit(
        RunConfig(_cfg(200), hyper, chunk_steps=100),
        to_device(stores["train"]),
        GOALS,
        tmp_path,
        val_store=to_device(stores["val"]),
        quiet=True,
    )
    val = summary["val"]
    assert val["snapshots"] > 20
    # The run folder's learning curves: in the plot area of the loss panel and of the NRS panel, the
    # run's own lines (the first series colour) and its grey baselines (legends lie below it).
    import cv2

    from ovgjax.viz.charts import _COLOURS, GREY

    img = cv2.imread(str(tmp_path / "learning_curve.png"))
    assert img is not None and img.shape[1] > 2 * 420
    plot = img[56:337].astype(int)

    def near(panel, colour):  # pixels within 30 of a colour in every channel (lines are anti-aliased)
        return (np.abs(panel - np.array(colour)) <= 30).all(-1).sum()

    for panel in (plot[:, : img.shape[1] // 2], plot[:, img.shape[1] // 2 :]):
        assert near(panel, _COLOURS[0]) > 100 and near(panel, GREY) > 100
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
    cfg = _cfg(20)  # the configuration and chunk of the tests below: one compiled program for all
    bad = Hyper.default()._replace(learning_rate=jnp.float32(jnp.nan))
    state = init_state(jax.random.key(1), cfg, Hyper.default())
    new, m = jax.jit(make_train_chunk(cfg, GOALS, 10))(state, bad, train)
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
    # The reference code's definitions, on that graph and a second one where the visited node
    # is the best and candidates 2 and 3 tie on a new edge 2-3: our ESA skips the tie (6 of 6
    # right), the reference counts it wrong (6 of 8) and averages per graph, (1 + 0.75) / 2;
    # MDT over all nodes: the highest-scored and the best node are both node 0.
    v2 = jnp.array([0.95, 0.2, 0.9, 0.9])
    edges2 = edges[0].at[2, 3].set(1.0).at[3, 2].set(1.0)
    two = GraphBatch(
        jnp.zeros((2, 4, 1)),
        jnp.zeros((2, 4, 1)),
        jnp.concatenate([mu, mu]),
        jnp.stack([edges[0], edges2]),
        jnp.ones((2, 4), bool),
    )
    m2 = summarise(ovgnet_metrics(jnp.stack([v_hat[0], jnp.array([0.9, 0.1, 0.3, 0.8])]), jnp.stack([v[0], v2]), two))
    assert m2["esa"] == 1.0 and abs(m2["esa_ref"] - 0.875) < 1e-6
    # Ours: graph 1 as above (1 m), graph 2 picks candidate 3, the best candidate is 2 (1 m);
    # the reference's: graph 1 from node 3 to node 2 (1 m), graph 2 from node 0 to node 0.
    assert abs(m2["mdt_m"] - 1.0) < 1e-6 and abs(m2["mdt_ref_m"] - 0.5) < 1e-6


def test_resumed_run_equals_uninterrupted_and_nan_keeps_last_checkpoint(stores, tmp_path, monkeypatch):
    from ovgjax.train import RunConfig, fit, folder, load_checkpoint
    from ovgjax.train.folder import CHECKPOINT

    train = to_device(stores["train"])
    cfg = _cfg(20)
    hyper = Hyper.default()
    run = RunConfig(cfg, hyper, chunk_steps=10)
    full, _ = fit(run, train, GOALS, tmp_path / "full", quiet=True)
    # The same run interrupted after one chunk, then started again on its folder.
    _, paused = fit(run, train, GOALS, tmp_path / "resumed", quiet=True, max_chunks=1)
    assert paused["stopped"] == "paused" and paused["step"] == 10
    # A row written before a kill and before its checkpoint: the resumed run neither repeats nor keeps it.
    log = tmp_path / "resumed" / "metrics.jsonl"
    log.write_text(log.read_text() + json.dumps({"step": 20, "loss": -1.0}) + "\n")
    resumed, summary = fit(run, train, GOALS, tmp_path / "resumed", quiet=True)
    assert int(resumed.step) == 20 and summary["stopped"] == "finished"
    for a, b in zip(jax.tree_util.tree_leaves(full.params), jax.tree_util.tree_leaves(resumed.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    rows = [json.loads(x) for x in log.read_text().splitlines()]
    assert [r["step"] for r in rows] == [10, 20] and rows[-1]["loss"] > 0
    # Run again when finished: nothing is trained or written.
    before_log, before_ckpt = log.read_bytes(), (tmp_path / "resumed" / CHECKPOINT).read_bytes()
    _, again = fit(run, train, GOALS, tmp_path / "resumed", quiet=True)
    assert again == {"stopped": "already finished", "step": 20}
    assert log.read_bytes() == before_log and (tmp_path / "resumed" / CHECKPOINT).read_bytes() == before_ckpt
    # A NaN learning rate on a resumed run (the configuration check set aside for this part): the run
    # stops with the last good metrics, and the checkpoint on disk is the last good one.
    monkeypatch.setattr(folder, "run_identity", lambda *a: {"same": "run"})
    fit(run, train, GOALS, tmp_path / "nan", quiet=True, max_chunks=1)
    before = load_checkpoint(tmp_path / "nan" / CHECKPOINT, full)
    nan = RunConfig(cfg, hyper._replace(learning_rate=jnp.float32(jnp.nan)), chunk_steps=10)
    state, summary = fit(nan, train, GOALS, tmp_path / "nan", quiet=True)
    assert "non-finite" in summary["stopped"] and int(state.step) == 10 and summary["step"] == 10
    assert np.isfinite(summary["loss"])
    after = load_checkpoint(tmp_path / "nan" / CHECKPOINT, full)
    for a, b in zip(jax.tree_util.tree_leaves(before.params), jax.tree_util.tree_leaves(after.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_the_best_chunk_survives_a_pause(stores, tmp_path):
    """With selection houses, the best chunk's parameters and record (``best.npz``) are kept across
    a pause: the resumed run ends with the best step and best parameters of an uninterrupted one."""
    from ovgjax.train import RunConfig, fit
    from ovgjax.train.folder import BEST

    train, select = to_device(stores["train"]), to_device(stores["val"])
    cfg, hyper = _cfg(20), Hyper.default()
    run, kw = RunConfig(cfg, hyper, chunk_steps=10), dict(quiet=True, select_store=select)
    _, full = fit(run, train, GOALS, tmp_path / "full", **kw)
    _, paused = fit(run, train, GOALS, tmp_path / "resumed", max_chunks=1, **kw)
    assert paused["stopped"] == "paused" and paused["best_step"] == 10 and (tmp_path / "resumed" / BEST).is_file()
    _, resumed = fit(run, train, GOALS, tmp_path / "resumed", **kw)
    assert resumed["stopped"] == "finished" and resumed["best_step"] == full["best_step"]
    assert resumed["select"] == full["select"]
    for a, b in zip(jax.tree_util.tree_leaves(full["best_params"]), jax.tree_util.tree_leaves(resumed["best_params"])):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_a_run_resumes_only_itself(stores, tmp_path):
    from ovgjax.train import RunConfig, fit

    train = to_device(stores["train"])
    cfg, hyper = _cfg(20), Hyper.default()
    fit(
        RunConfig(cfg, hyper, chunk_steps=10),
        train,
        GOALS,
        tmp_path,
        quiet=True,
        max_chunks=1,
        identity={"data": "abc"},
    )
    changes = {
        "hyper.learning_rate": dict(hyper=hyper._replace(learning_rate=jnp.float32(1e-2))),
        "chunk_steps": dict(chunk_steps=5),
        "train.total_steps": dict(train=_cfg(40)),
        "train.model.use_visual": dict(train=_cfg(20, use_visual=False)),
        "data": dict(identity={"data": "abd"}),
        "seeds": dict(seeds=(0, 1)),
    }
    for key, change in changes.items():
        args = dict(train=cfg, hyper=hyper, chunk_steps=10, identity={"data": "abc"}) | change
        identity = args.pop("identity")
        with pytest.raises(ValueError, match=rf"another configuration \({key}: .*--fresh"):
            fit(RunConfig(**args), train, GOALS, tmp_path, quiet=True, identity=identity)
    # --fresh starts over with the new configuration; the old log goes.
    again = RunConfig(_cfg(20), hyper._replace(learning_rate=jnp.float32(1e-2)), chunk_steps=10, fresh=True)
    state, summary = fit(again, train, GOALS, tmp_path, quiet=True, identity={"data": "abc"})
    assert summary["stopped"] == "finished" and int(state.step) == 20
    assert [json.loads(x)["step"] for x in (tmp_path / "metrics.jsonl").read_text().splitlines()] == [10, 20]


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
    from ovgjax.train import RunConfig, fit

    train = to_device(stores["train"])
    cfg, hyper = _cfg(20), Hyper.default()
    both, summary = fit(RunConfig(cfg, hyper, 10, seeds=(3, 4)), train, GOALS, tmp_path / "both", quiet=True)
    alone, _ = fit(RunConfig(cfg, hyper, 10, seed=4), train, GOALS, tmp_path / "alone", quiet=True)

    # Seed 4 in the vmapped pair starts from, and draws, what it does alone: up to float
    # rounding, which Adam's normalised steps amplify where a gradient is near zero or a unit
    # sits at its ReLU's kink (measured: 0.04% of the norm of the whole parameter vector; one
    # small bias leaf alone 1.9%). Seed 3, another initialisation and other batches, is an
    # unrelated model: 141% of the norm.
    def flat(tree, member=None):
        leaves = [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]
        return np.concatenate([np.ravel(x if member is None else x[member]) for x in leaves])

    pair, single, other = flat(both.params, 1), flat(alone.params), flat(both.params, 0)
    assert np.linalg.norm(pair - single) <= 0.005 * np.linalg.norm(single)
    assert np.linalg.norm(other - single) >= 0.5 * np.linalg.norm(single)
    assert summary["stopped"] == "finished" and [r["seed"] for r in summary["runs"]] == [3, 4]
    # A list of one seed is a stack of one, trained by the single model's program: bit for bit the seed alone.
    listed, _ = fit(RunConfig(cfg, hyper, 10, seeds=(4,)), train, GOALS, tmp_path / "listed", quiet=True)
    np.testing.assert_array_equal(flat(listed.params, 0), single)
    assert (tmp_path / "listed" / "seed-4" / "metrics.jsonl").is_file()
    for s in (3, 4):
        lines = (tmp_path / "both" / f"seed-{s}" / "metrics.jsonl").read_text().splitlines()
        assert [json.loads(x)["step"] for x in lines] == [10, 20]
    with pytest.raises(ValueError, match="distinct"):
        fit(RunConfig(cfg, hyper, 10, seeds=(1, 1)), train, GOALS, tmp_path / "bad", quiet=True)


@pytest.mark.parametrize(
    "model",
    [dict(), dict(num_layers=6, width=256, head_width=32, out_hidden=32, slot_width=16)],
    ids=["gather-bound", "gcn-bound"],
)
def test_the_memory_estimate_matches_the_compiled_program(stores, model):
    """``train_memory`` from the shapes against XLA's own figure for the
    compiled chunk (temporaries, arguments and outputs), in each of the two
    regimes its peak can be in."""
    import dataclasses

    cfg = _cfg(2)
    cfg = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, **model))
    dev = to_device(stores["train"])
    hyper = Hyper.default()
    state = jax.eval_shape(lambda: init_state(jax.random.key(0), cfg, hyper))
    m = jax.jit(make_train_chunk(cfg, GOALS, 2)).lower(state, hyper, dev).compile().memory_analysis()
    measured = m.temp_size_in_bytes + m.argument_size_in_bytes + m.output_size_in_bytes
    est = train_memory(cfg.model, cfg.batch_size, dev.pos.shape[1], 1, nbytes(stores["train"]))
    assert 0.8 <= est.total / measured <= 1.25, (est, measured)
    assert 0.75 <= est.step / m.temp_size_in_bytes <= 1.3
    # Seeds side by side cost their count in step arrays and state, not in stores.
    three = train_memory(cfg.model, cfg.batch_size, dev.pos.shape[1], 3, nbytes(stores["train"]))
    assert (three.step, three.state, three.stores) == (3 * est.step, 3 * est.state, est.stores)


@pytest.fixture(scope="module")
def data_dir(collected):
    """The store on disk, as `ovgjax generate ovgs` wrote it (not to be changed: copy it first)."""
    return collected[1]


SMALL = ["--layers", "1", "--width", "16", "--head-width", "16", "--out-hidden", "16", "--batch", "8", "--chunk", "1"]


def _main(argv, capsys):
    """(exit status, stdout, stderr) of one ovgjax command run in this process."""
    from ovgjax.cli import main

    try:
        main([str(a) for a in argv])
        code = 0
    except SystemExit as done:
        code = done.code if isinstance(done.code, int) else 1
        if not isinstance(done.code, int) and done.code is not None:
            print(done.code, file=sys.stderr)
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


@pytest.mark.parametrize(
    "argv,lower",
    [
        (["train", *SMALL, "--batch", 4096, "--seeds", "0,1"], "lower --batch (at most"),
        (
            ["sweep", "--layers", 1, "--width", 16, "--batch", 4096, "--steps", 1, "--chunk", 1],
            "fewer configurations (8",
        ),
    ],
    ids=["train", "sweep"],
)
def test_a_batch_that_cannot_fit_is_refused_before_compiling(data_dir, tmp_path, capsys, monkeypatch, argv, lower):
    """With the device's free memory capped at 256 MiB, a batch whose
    estimate exceeds it exits 2 in one line with the estimate and what to
    lower; nothing is trained or written. The batch it names fits, one more
    does not."""
    import re

    from ovgjax import checks
    from ovgjax.dataset.storage import load_store
    from ovgjax.train import model_config

    cap = 256 * 2**20
    monkeypatch.setattr(checks, "device_memory_bytes", lambda: cap)
    code, _, err = _main([*argv, "--data", data_dir, "--out", tmp_path / "run"], capsys)
    assert code == 2 and "needs about" in err and lower in err, err
    assert "GiB free" in err.strip().splitlines()[-1], err  # one line, below the usage
    assert not list((tmp_path / "run").glob("*.npz")) and not (tmp_path / "run" / "metrics.jsonl").exists()
    if argv[0] == "train":
        fits = int(re.search(r"at most (\d+) fits", err).group(1))
        train, val = load_store(data_dir / "train")[0], load_store(data_dir / "val")[0]
        model = model_config(train, TABLE, 1, 16, head_width=16, out_hidden=16)
        size = lambda b: train_memory(model, b, train.pos.shape[1], 2, nbytes(train) + nbytes(val)).total
        assert size(fits) <= cap < size(fits + 1)


def test_train_publishes_once_resumes_only_itself_and_nothing_untrained(data_dir, tmp_path, capsys):
    """Runs with the README example's training settings (its compiled chunk, from the cache)."""
    run = tmp_path / "run"
    code, out, _ = _main(["train", "--data", data_dir, "--out", run, *README_TRAIN], capsys)
    assert code == 0 and "finished at step 20" in out
    files = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    assert {"params.npz", "model.json", "summary.json", "metrics.jsonl", "checkpoint.npz"} <= set(files)
    assert not [p for p in run.iterdir() if p.name.endswith(".tmp")]
    # The same command again: finished, nothing written.
    code, out, _ = _main(["train", "--data", data_dir, "--out", run, *README_TRAIN], capsys)
    assert code == 0 and "finished at step 20; nothing changed" in out
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == files
    # Anything different is refused, saying what differs.
    for change, differs in (
        (["--lr", "1e-2"], "hyper.learning_rate: 0.001"),
        (["--no-visual"], "train.model.use_visual: true -> false"),
        (["--steps", 40], "train.total_steps: 20 -> 40"),
    ):
        argv = ["train", "--data", data_dir, "--out", run, *README_TRAIN, *change]
        code, _, err = _main(argv, capsys)
        assert (
            code != 0
            and f"{run / 'checkpoint.npz'}" in err
            and differs in err.replace("True", "true").replace("False", "false")
        ), err
        assert "--fresh" in err
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == files
    # A learning rate that overflows at the first step: exit 1 with a hint, and no model at all.
    bad = tmp_path / "diverged"
    code, _, err = _main(["train", "--data", data_dir, "--out", bad, *README_TRAIN, "--lr", "1e39"], capsys)
    assert code == 1 and "non-finite" in err and "Lower the learning rate" in err
    assert not (bad / "params.npz").exists() and not (bad / "summary.json").exists()
    # Far too large a step: whatever the loss does, the model kept has finite losses on the unseen houses.
    huge = tmp_path / "huge"
    code, _, err = _main(["train", "--data", data_dir, "--out", huge, "--steps", 3, *SMALL, "--lr", "1e30"], capsys)
    if (huge / "summary.json").exists():
        kept = json.loads((huge / "summary.json").read_text())
        assert kept["val"]["loss"] is not None and np.isfinite(kept["val"]["loss"]), kept["val"]
    assert code == 0 or "non-finite" in err
    # More steps than int32 holds, from epochs: refused before anything compiles.
    code, _, err = _main(["train", "--data", data_dir, "--out", tmp_path / "e", "--epochs", "1e9", *SMALL], capsys)
    assert code == 2 and "more than int32 holds" in err
    # A log line that is not a metrics row is named, with the remedy, before anything compiles.
    import shutil

    damaged = tmp_path / "damaged"
    shutil.copytree(run, damaged)
    with open(damaged / "metrics.jsonl", "a") as f:
        f.write("[1, 2]\n")
    code, _, err = _main(["train", "--data", data_dir, "--out", damaged, *README_TRAIN], capsys)
    assert code == 2 and f"{damaged / 'metrics.jsonl'}:3: not a metrics row" in err and "--fresh" in err
    log = (damaged / "metrics.jsonl").read_text().splitlines()
    (damaged / "metrics.jsonl").write_text("\n".join(log[:2]) + "\n" + log[1][: len(log[1]) // 2])  # cut mid-row
    code, _, err = _main(["train", "--data", data_dir, "--out", damaged, *README_TRAIN], capsys)
    assert code == 2 and f"{damaged / 'metrics.jsonl'}:3: not a JSON line" in err and "--fresh" in err
    # --fresh, then a run that fails: no earlier model is left looking current.
    code, _, err = _main(
        ["train", "--data", data_dir, "--out", damaged, *README_TRAIN, "--lr", "1e39", "--fresh"], capsys
    )
    assert code == 1 and not any((damaged / n).exists() for n in ("params.npz", "model.json", "summary.json"))


def _truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _flip(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _edit_manifest(change):
    def edit(folder):
        path = folder / "train" / "manifest.json"
        doc = json.loads(path.read_text())
        change(doc)
        path.write_text(json.dumps(doc))

    return edit


def _shard_without_pos(folder):
    import hashlib

    shard = folder / "train" / "shard-00000.npz"
    with np.load(shard) as data:
        kept = {k: data[k] for k in data.files if k != "pos"}
    np.savez_compressed(shard, **kept)
    _edit_manifest(lambda d: d["shards"][0].update(sha256=hashlib.sha256(shard.read_bytes()).hexdigest()))(folder)


def _shard_with_nan_labels(folder):
    import hashlib

    shard = folder / "train" / "shard-00000.npz"
    with np.load(shard) as data:
        kept = {k: data[k] for k in data.files}
    kept["values"] = np.where(np.arange(kept["values"].size).reshape(kept["values"].shape) == 0, np.nan, kept["values"])
    np.savez_compressed(shard, **kept)
    _edit_manifest(lambda d: d["shards"][0].update(sha256=hashlib.sha256(shard.read_bytes()).hexdigest()))(folder)


def _val_is_a_copy_of_train(folder):
    import shutil

    shutil.rmtree(folder / "val")
    shutil.copytree(folder / "train", folder / "val")


def _two_collections(folder):
    for split, run in (("train", "0a0a0a0a0a0a"), ("val", "1b1b1b1b1b1b")):
        path = folder / split / "manifest.json"
        doc = json.loads(path.read_text())
        doc["config"]["collection"] = run
        path.write_text(json.dumps(doc))


# (what is damaged, the damage, what the message must say): every one ends before anything compiles.
DAMAGED_DATA = [
    ("shard truncated", lambda f: _truncate(f / "train" / "shard-00000.npz"), "shard-00000.npz: checksum mismatch"),
    ("manifest not JSON", lambda f: (f / "val" / "manifest.json").write_text("{"), "val/manifest.json: cannot read"),
    ("no sha256", _edit_manifest(lambda d: d["shards"][0].pop("sha256")), "a shard entry lacks sha256"),
    ("counts", _edit_manifest(lambda d: d.update(snapshots=d["snapshots"] + 1)), "the manifest counts"),
    ("shard field", _shard_without_pos, "shard-00000.npz: the shard lacks pos"),
    ("no table dim", _edit_manifest(lambda d: d["config"].pop("text_table_dim")), "None-d text embeddings"),
    ("NaN labels", lambda f: _shard_with_nan_labels(f), "values hold NaN or infinite numbers"),
    ("val is train", _val_is_a_copy_of_train, "val/manifest.json: holds the 'train' split, not 'val'"),
    ("two collections", _two_collections, "train/ and val/ come from different collections (0a0a0a0a0a0a and"),
]


@pytest.mark.parametrize("damage,message", [d[1:] for d in DAMAGED_DATA], ids=[d[0] for d in DAMAGED_DATA])
def test_damaged_data_is_named(data_dir, tmp_path, capsys, damage, message):
    import shutil

    shutil.copytree(data_dir, tmp_path / "ovgs")
    damage(tmp_path / "ovgs")
    argv = ["train", "--data", tmp_path / "ovgs", "--out", tmp_path / "run", "--steps", 2, *SMALL]
    code, _, err = _main(argv, capsys)
    assert code != 0 and message in err, err
    assert not (tmp_path / "run").exists()


# The README example's training as ``ovgjax train`` flags.
README_TRAIN = ["--steps", 20, "--chunk", 10, "--layers", 2, "--width", 32, "--batch", 8]


@pytest.fixture(scope="module")
def trained(readme_pipeline):
    """The README example's run folder (model, checkpoint, logs): to damage,
    to resume, and the DAgger round's model (not to be changed: copy it first)."""
    return readme_pipeline[2] / "model"


DAMAGED_MODEL = [
    ("params truncated", "params.npz", _truncate, "params.npz: damaged or truncated"),
    ("params bit flip", "params.npz", _flip, "params.npz: damaged or truncated"),
    ("model.json", "model.json", lambda p: p.write_text("[1, 2"), "model.json: not valid JSON"),
    ("model.json keys", "model.json", lambda p: p.write_text('{"width": 3}'), "model.json: not an OVGNet"),
    ("params missing", "params.npz", lambda p: p.unlink(), "params.npz: missing"),
]


@pytest.mark.parametrize("name,damage,message", [d[1:] for d in DAMAGED_MODEL], ids=[d[0] for d in DAMAGED_MODEL])
def test_damaged_model_and_checkpoint_are_named(data_dir, trained, tmp_path, capsys, name, damage, message):
    import shutil

    shutil.copytree(trained, tmp_path / "model")
    damage(tmp_path / "model" / name)
    code, _, err = _main(["eval", "--agents", "ovgnav", "--model", tmp_path / "model", "--out", tmp_path], capsys)
    assert code == 2 and message in err, err


def test_a_damaged_checkpoint_is_named(data_dir, trained, tmp_path, capsys):
    import shutil

    shutil.copytree(trained, tmp_path / "ckpt")
    _flip(tmp_path / "ckpt" / "checkpoint.npz")
    code, _, err = _main(["train", "--data", data_dir, "--out", tmp_path / "ckpt", "--steps", 2, *SMALL], capsys)
    assert code != 0 and "checkpoint.npz: damaged or truncated" in err and "--fresh" in err, err


UNREADABLE = [  # (case, whose file, the file)
    ("train shard", "data", "train/shard-00000.npz"),
    ("val manifest", "data", "val/manifest.json"),
    ("model params", "model", "params.npz"),
    ("model config", "model", "model.json"),
]


@pytest.mark.parametrize("name,where,file", UNREADABLE, ids=[u[0] for u in UNREADABLE])
def test_an_unreadable_file_is_named_with_the_os_reason(
    data_dir, trained, tmp_path, capsys, monkeypatch, name, where, file
):
    """A file the user may not read exits 2 in one line naming it, the OS's
    reason and the remedy (read access, not new data), before anything
    compiles. The suite runs as root, which reads anything, so the refusal
    of ``open`` is mocked for that one path."""
    import builtins
    import errno
    import io

    path = (data_dir if where == "data" else trained) / file
    real_open = builtins.open

    def refusing(f, *args, **kwargs):
        if str(f) == str(path):
            raise PermissionError(errno.EACCES, "Permission denied", str(f))
        return real_open(f, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", refusing)
    monkeypatch.setattr(io, "open", refusing)  # pathlib's
    if where == "data":
        argv = ["train", "--data", data_dir, "--out", tmp_path / "run", *README_TRAIN]
    else:
        argv = ["eval", "--agents", "ovgnav", "--model", trained, "--out", tmp_path / "run"]
    code, _, err = _main(argv, capsys)
    assert code == 2 and "Traceback" not in err and (where == "model" or err.count("\n") == 1), err  # eval: usage too
    assert f"{path}: cannot be read (Permission denied); give the user running ovgjax read access" in err, err
    assert not (tmp_path / "run").exists()


def test_kill_9_during_training_then_resume_equals_an_uninterrupted_run(data_dir, trained, tmp_path, capsys):
    """A real ``kill -9`` of ``ovgjax train`` between its two chunks: run again,
    it resumes from the checkpoint, ends with the parameters of the run never
    interrupted (``trained``: the README's ``ovgjax.train.run`` of the same
    settings) and logs each chunk once."""
    import os
    import subprocess
    import time
    from pathlib import Path

    argv = ["train", "--data", data_dir, *README_TRAIN]
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "OVGJAX_JAX_CACHE": str(root / ".jax_cache")}
    cmd = [sys.executable, "-m", "ovgjax.cli", *map(str, argv), "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    log = tmp_path / "metrics.jsonl"
    deadline = time.monotonic() + 300
    while proc.poll() is None and not (tmp_path / "checkpoint.npz").is_file():
        assert time.monotonic() < deadline, "the training never wrote a checkpoint"
        time.sleep(0.01)
    proc.kill()
    proc.wait()
    assert proc.returncode == -9 and not (tmp_path / "params.npz").exists()  # killed mid-run
    assert _main([*argv, "--out", tmp_path], capsys)[0] == 0
    whole, killed = (np.load(d / "params.npz") for d in (trained, tmp_path))
    assert sorted(whole.files) == sorted(killed.files)
    for k in whole.files:
        np.testing.assert_array_equal(whole[k], killed[k], err_msg=k)
    assert [json.loads(x)["step"] for x in log.read_text().splitlines()] == [10, 20]


def test_a_diverged_sweep_member_is_never_ranked_and_the_json_stays_json(data_dir, tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["sweep", "--data", data_dir, "--out", out, "--lr", "3e-4,1e39", "--beta", "100", "--seeds", 1]
    code, text, err = _main([*argv, "--steps", 2, "--chunk", 1, "--batch", 8, "--layers", 1, "--width", 16], capsys)
    assert code == 0, err

    def no_nan(name):
        raise AssertionError(f"sweep.json holds {name}, which is not JSON")

    doc = json.loads((out / "sweep.json").read_text(), parse_constant=no_nan)
    diverged = [r for r in doc["configs"] if r["diverged"]]
    assert [r["lr"] for r in diverged] == [1e39] and "not finite" in diverged[0]["reason"]
    metrics = [k for k in doc["best"] if k not in ("lr", "beta", "seed", "diverged")]
    assert {"loss", "nrs"} <= set(metrics) and all(diverged[0][k] is None for k in metrics), diverged[0]
    assert doc["best"]["lr"] == 3e-4 and "1 diverged configuration left out" in text


def test_mixed_collection_and_a_dagger_round_through_the_command(collected, trained, tmp_path):
    """``ovgjax generate ovgs`` on the tiny preset with small cameras: the
    oracle's graphs (the fixture's collection), then a second round
    collected by a mix of the oracle and OVG-Nav with the README example's
    model and appended (DAgger). The second round's oracle episodes run the
    first round's program (same batch, budget and simulator), from the
    compilation cache. (Exploration with random subgoals is collected by the
    library in test_dataset.)"""
    import shutil

    from ovgjax.cli.dataset import generate_ovgs

    first, root = collected
    data = tmp_path / "ovgs"
    shutil.copytree(root, data)
    assert first["splits"]["train"]["by_policy"]["oracle"]["episodes"] == 12
    # Agent steps up to each stop, at most the rollout's length per episode.
    steps = first["splits"]["train"]["env_steps"]
    assert 0 < steps <= 12 * first["rollout_steps"]["oracle"] and first["splits"]["train"]["env_steps_per_s"] > 0
    mix = ["--policy", "oracle:0.5,ovgnav:0.5", "--model", str(trained), "--append"]
    second = generate_ovgs([*mix, *COLLECT, "--out", str(data)])
    by_policy = second["splits"]["train"]["by_policy"]
    assert set(by_policy) == {"oracle", "ovgnav"} and all(p["episodes"] == 6 for p in by_policy.values())
    assert second["splits"]["train"]["dropped"] == 0
    store, manifest = load_store(data / "train")
    assert [r["policy"] for r in manifest["config"]["rounds"]] == [{"oracle": 1.0}, {"oracle": 0.5, "ovgnav": 0.5}]
    assert store.pos.shape[0] == 24 and set(np.unique(store.source).tolist()) == {0, 2}
    assert manifest["snapshots"] == first["splits"]["train"]["snapshots"] + second["splits"]["train"]["snapshots"]


def test_a_collection_too_large_for_the_free_memory_is_refused_and_the_store_kept(
    collected, tmp_path, monkeypatch, capsys
):
    """``ovgjax generate ovgs`` over a good store with less free memory than
    XLA's figure for the collector's program, though more than the OVGs'
    lower bound that the flags are checked against: exit 2 in one line that
    names --batch, the figure and what to lower, before the program runs;
    the store is unchanged and no staging is left. (The fixture's program,
    from the compilation cache.)"""
    import shutil

    from ovgjax.cli.dataset import generate_ovgs
    from ovgjax.rollout import batches

    data = tmp_path / "ovgs"
    shutil.copytree(collected[1], data)
    # (The folder's lock names this test's process, which holds it till it ends.)
    files = lambda: {
        p.relative_to(data): p.read_bytes() for p in data.rglob("*") if p.is_file() and p.name != ".ovgjax.lock"
    }
    before = files()
    monkeypatch.setattr(batches, "device_memory_bytes", lambda: 2**20)
    with pytest.raises(SystemExit) as err:
        generate_ovgs([*COLLECT, "--out", str(data)])
    said = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.value.code == 2
    assert said.startswith("ovgjax generate ovgs: --batch 12: a batch of 12 rollouts needs "), said
    assert "MiB an environment), more than the device's 1 MiB free; not one fits" in said and "lower --batch" in said
    assert files() == before and not (data / ".staging").exists()


def test_the_readme_pipeline_trains_a_model_and_reports_online_nrs(readme_pipeline):
    """The README's collect -> train -> eval example: the run validates on
    unseen houses and publishes its model, and the evaluation reports the
    online ranking of every agent's own decisions, OVG-Nav with that model
    beside the rule agents."""
    scope, printed, root = readme_pipeline
    summary, doc = scope["summary"], scope["doc"]
    assert summary["stopped"] == "finished" and summary["step"] == 20 and 0 <= summary["val"]["nrs"] <= 1
    published = {p.name for p in (root / "model").iterdir()}
    assert {"model.json", "params.npz", "summary.json", "learning_curve.png"} <= published
    assert printed.rstrip().splitlines()[-1].startswith(f"val NRS {summary['val']['nrs']:.3f}, SR")
    for agent in ("ovgnav", "committed-random", "farthest"):  # the rule agents run beside OVG-Nav
        online = doc["summaries"][agent]["online"]
        assert online["agent"]["decisions"] > 0 and 0 <= online["agent"]["nrs"] <= 1
        assert {"random", "newest", "farthest", "nearest", "least_observed"} <= set(online)
        assert doc["summaries"][agent]["episode_stats"]["decisions_mean"] >= 1
        # Every failed episode has one cause.
        s = doc["summaries"][agent]
        assert sum(s["failures"]["overall"].values()) == s["success"].count(False)
        assert [c is None for c in s["failure_cause"]] == s["success"]
        targets = doc["summaries"][agent]["online_targets"]
        assert 0 < targets["agent"]["decisions"] <= online["agent"]["decisions"]
    report = (root / "eval" / "report.md").read_text()
    assert "Online: ranking at the agent's own decisions" in report and "Online, per target" in report
    # record=1: OVG-Nav's scored episode drawn and recorded from the scored run (no run of its own).
    written = sorted(p.name for p in (root / "eval" / "recordings").iterdir())
    assert written == [f"ovgnav-clean_{doc['episodes'][0]}.{x}" for x in ("png", "rrd")]
