"""The trajectory store: every derived snapshot equals the live OVG it
stands for, collection with a mix of policies, the store's format."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ovgjax.dataset import (
    assign_policies,
    candidates,
    collecting_policy,
    decision_steps,
    from_ovgs,
    history_size,
    snapshot_batch,
    to_device,
)
from ovgjax.dataset.storage import load_store, save_store
from ovgjax.nav.values import graph_batch
from ovgjax.ovg import OVGSpec
from ovgjax.perception import goal_tables, text_table
from ovgjax.perception.features import object_value_labels
from ovgjax.rollout import batch_inputs, fit_boxes, make_rollout
from ovgjax.scene import PRESETS, generate_split
from ovgjax.sim import CameraSpec, SimConfig, SimParams, make_sim

SIM = SimConfig(camera=CameraSpec(width=32, height=24), panorama_view=CameraSpec(width=8, height=12, hfov_deg=30.0))
TABLE = text_table()
GOALS = goal_tables(TABLE)
SPEC = OVGSpec(max_nodes=32, feat_dim=TABLE.dim, panorama_candidates=True)


def _live_run(policy_name: str, max_steps: int, n: int):
    """A collecting rollout on ``n`` tiny training episodes that also traces the
    whole live OVG at every step; (episodes, store, live OVGs [T, B, ...])."""
    episodes, houses, _ = generate_split(PRESETS["tiny"], "train")
    episodes = sorted(episodes, key=lambda e: -e.geodesic_distance_m)[:n]
    cfg = fit_boxes(SIM, episodes, houses)
    t = houses[episodes[0].house_seed].grids.transform
    spec = dataclasses.replace(SPEC, history=history_size(SPEC))
    policy, make_inputs = collecting_policy(policy_name, t, TABLE, cfg, spec)
    run = make_rollout(make_sim(cfg), policy, max_steps, trace=lambda obs, ps: (ps.decisions, ps.ovg))
    scenes, starts, fields, _ = batch_inputs(episodes, houses, cfg)
    goals = jnp.array([e.goal_category for e in episodes], jnp.int32)
    out = run(
        scenes, starts, SimParams(jnp.zeros(n), jnp.zeros(n)), make_inputs(goals, starts, fields), jax.random.key(3)
    )
    decisions, live = out.trace
    final = jax.tree_util.tree_map(np.asarray, out.policy_state.ovg)
    values, known = jax.vmap(lambda o, f, s: object_value_labels(o, f, t.origin_xy, t.cell_size_m, s))(
        out.policy_state.ovg, fields, starts
    )
    store, counts = from_ovgs(
        final,
        np.asarray(values),
        np.asarray(known),
        np.asarray(goals),
        decision_steps(np.asarray(decisions)),
        np.asarray(live.current),
    )
    return episodes, store, counts, live


@pytest.fixture(scope="module")
def live_run():
    # The exploring agent (random subgoals) revisits and looks around, which
    # rewrites placeholders: the case the history log exists for, beside the
    # growth that every policy's graphs share. (The oracle's graphs, which
    # never rewrite, are collected through the command and checked snapshot
    # by snapshot against their store's own times in test_train.)
    return "random", *_live_run("random", 60, 3)


def test_every_snapshot_equals_the_live_ovg_at_its_step(live_run):
    name, episodes, store, counts, live = live_run
    assert counts["dropped"] == 0 and counts["overflowed"] == 0
    snaps = np.asarray(store.snapshots)
    assert len(snaps) >= 2 * len(episodes)
    derived = snapshot_batch(to_device(store), jnp.arange(len(snaps)), GOALS)
    rewritten = 0
    for k, (tr, t, current) in enumerate(snaps):
        ovg = jax.tree_util.tree_map(lambda x, t=t, tr=tr: x[t, tr], live)
        want = graph_batch(ovg, GOALS, store.goal[tr])
        got = jax.tree_util.tree_map(lambda x, k=k: x[k : k + 1], derived.graphs)
        for field in ("valid", "edges", "mu", "visual"):
            np.testing.assert_array_equal(
                np.asarray(getattr(got, field)),
                np.asarray(getattr(want, field)),
                err_msg=f"{name}: {field} of snapshot {k} (trajectory {tr}, step {t})",
            )
        np.testing.assert_allclose(np.asarray(got.psi), np.asarray(want.psi), atol=1e-6, err_msg=f"{name}: psi")
        assert current == int(ovg.current)
        # A placeholder that shows another value now than at the end of the trajectory.
        final = np.asarray(store.table)[np.maximum(store.feat_idx[tr], 0)]
        rewritten += int(np.any(np.asarray(ovg.observed) & np.any(np.asarray(ovg.feat) != final, -1)))
    assert int(np.asarray(store.hist_idx >= 0).sum()) > 0, "the exploring agent rewrote no placeholder"
    assert rewritten > 0


def test_no_candidate_of_a_snapshot_is_without_a_view(live_run):
    _, _, store, _, _ = live_run
    snap = snapshot_batch(to_device(store), jnp.arange(store.snapshots.shape[0]), GOALS)
    g = snap.graphs
    seen = np.asarray(jnp.any(g.visual.reshape(*g.valid.shape, 12, -1) != 0, -1).any(-1))
    cand = np.asarray(candidates(g))
    assert cand.any()
    assert not np.any(cand & ~seen), "a candidate without any observed placeholder"


def test_labels_mask_nodes_without_a_free_cell_near(live_run):
    _, _, store, _, _ = live_run
    valid = np.asarray(store.node_time) >= 0
    known = np.asarray(store.known)
    assert not np.any(known & ~valid)
    assert np.all(np.asarray(store.values)[~known] == 0)


def test_old_store_versions_are_refused_with_a_hint(live_run, tmp_path):
    _, _, store, _, _ = live_run
    save_store(tmp_path, [store], {"text_table_dim": TABLE.dim})
    back, _ = load_store(tmp_path)
    np.testing.assert_array_equal(back.snapshots, store.snapshots)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    manifest["version"] = 1
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=r"manifest.json: store version 1.*re-collect"):
        load_store(tmp_path)


def test_appending_a_round_adds_shards_and_refuses_other_settings(live_run, tmp_path):
    _, _, store, _, _ = live_run
    config = {"text_table_dim": TABLE.dim, "rounds": [{"policy": {"oracle": 1.0}}]}
    save_store(tmp_path, [store], config)
    manifest = save_store(tmp_path, [store], {**config, "rounds": [{"policy": {"ovgnav": 1.0}}]}, append=True)
    assert len(manifest["shards"]) == 2 and len(manifest["config"]["rounds"]) == 2
    both, _ = load_store(tmp_path)
    assert both.snapshots.shape[0] == 2 * store.snapshots.shape[0]
    with pytest.raises(ValueError, match="other settings"):
        save_store(tmp_path, [store], {"text_table_dim": 7}, append=True)


def test_new_splits_replace_the_store_only_when_both_are_whole(tmp_path):
    """``generate ovgs`` collects into ``.staging/`` and ``publish_splits``
    moves the finished splits over the old store; until it runs (a
    collection stopped in its validation split) the old store is untouched,
    and after it no staging or replaced folder is left."""
    from ovgjax.dataset.storage import publish_splits

    out, staging = tmp_path / "ovgs", tmp_path / "ovgs" / ".staging"
    for split in ("train", "val"):
        (out / split).mkdir(parents=True)
        (out / split / "manifest.json").write_text("old")
    (staging / "train").mkdir(parents=True)
    (staging / "train" / "manifest.json").write_text("new")  # stopped here, before val/
    assert [(out / s / "manifest.json").read_text() for s in ("train", "val")] == ["old", "old"]
    (staging / "val").mkdir()
    (staging / "val" / "manifest.json").write_text("new")
    publish_splits(staging, out, ["train", "val"])
    assert [(out / s / "manifest.json").read_text() for s in ("train", "val")] == ["new", "new"]
    assert sorted(p.name for p in out.iterdir()) == ["train", "val"]


def test_policy_assignment_keeps_the_proportions():
    owner = assign_policies(10, {"oracle": 0.5, "random": 0.3, "ovgnav": 0.2}, seed=1)
    assert sorted(np.bincount(owner, minlength=3).tolist()) == [2, 3, 5]
    np.testing.assert_array_equal(owner, assign_policies(10, {"oracle": 0.5, "random": 0.3, "ovgnav": 0.2}, seed=1))


def test_generate_ovgs_rejects_a_bad_mix_before_compiling(capsys):
    from ovgjax.cli.dataset import generate_ovgs

    for bad, said in (
        ("oracle:0.5,telepathy:0.5", "unknown policy"),
        ("oracle:-1", "positive"),
        ("ovgnav:1", "needs --model"),
    ):
        with pytest.raises(SystemExit) as err:
            generate_ovgs(["--policy", bad])
        assert err.value.code == 2 and said in capsys.readouterr().err


def test_deduplicated_table_gives_back_every_row_exactly():
    from ovgjax.dataset.snapshots import dedupe_rows

    rng = np.random.default_rng(0)
    base = rng.normal(size=(50, 8)).astype(np.float32)
    rows = base[rng.integers(0, 50, 400)]
    rows[:3] = 0.0  # unobserved-looking rows too
    table, inverse = dedupe_rows(rows)
    np.testing.assert_array_equal(table[inverse], rows)
    assert len(table) == len(np.unique(rows, axis=0))
    empty, none = dedupe_rows(np.zeros((0, 8), np.float32))
    assert empty.shape == (0, 8) and none.shape == (0,)


def test_the_collection_config_refuses_an_unknown_policy_or_preset():
    from ovgjax.dataset import CollectConfig

    assert CollectConfig(mix={"oracle": 0.5, "random": 0.5}).ovg_spec(8).feat_dim == 8
    for bad in ({"mix": {"teleport": 1.0}}, {"mix": {}}, {"preset": "hm3d"}):
        with pytest.raises(ValueError):
            CollectConfig(**bad)
