"""The README's first Python example runs as written, and the oracle it runs
reaches the goals by short paths and keeps each environment's path its own
(the batched rollout's end-to-end check); ``run_episodes`` on the example's
compiled program keeps batches and order."""

import contextlib
import io
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ovgjax.eval import episode_metrics, field_at
from ovgjax.nav import OracleInputs
from ovgjax.rollout import batch_inputs
from ovgjax.sim import SimParams


@pytest.fixture(scope="module")
def readme(readme_examples):
    """The README's first example run as written, then its compiled rollout on
    every validation episode, four at a time (the fields padded to the
    example's shape, so nothing compiles again): (the example's variables,
    what it printed, per-episode results, the first batch's output)."""
    blocks = readme_examples[:1]
    assert len(blocks[0].strip().splitlines()) <= 16
    out = io.StringIO()
    scope: dict = {}
    with contextlib.redirect_stdout(out):
        exec(compile(blocks[0], "README.md", "exec"), scope)
    episodes, houses, cfg, run = (scope[k] for k in ("episodes", "houses", "cfg", "run"))
    shape = scope["fields"].shape[1:]
    per_episode = {k: [] for k in ("called_stop", "final_dist_m", "travelled_m", "stop_step", "success", "spl")}
    first = None
    for s in range(0, len(episodes), 4):
        part = episodes[s : s + 4]
        scenes, starts, fields, t = batch_inputs(part, houses, cfg, shape)
        out4 = run(
            scenes, starts, SimParams(jnp.zeros(4), jnp.zeros(4)), OracleInputs(fields, starts), jax.random.key(0)
        )
        final = jax.vmap(lambda f, xy: field_at(f, xy, t.origin_xy, t.cell_size_m))(fields, out4.final.pose[:, :2])
        got = episode_metrics(out4.stopped, final, jnp.array([e.geodesic_distance_m for e in part]), out4.travelled_m)
        if first is None:
            first = out4
        for k, v in (("called_stop", out4.stopped), ("final_dist_m", final), ("travelled_m", out4.travelled_m),
                     ("stop_step", out4.stop_step), ("success", got.success), ("spl", got.spl)):  # fmt: skip
            per_episode[k].append(np.asarray(v))
        # Travelled distance is the sum of the recorded steps.
        steps = np.linalg.norm(np.diff(np.asarray(out4.poses)[:, :, :2], axis=0), axis=-1).sum(0)
        np.testing.assert_allclose(steps, np.asarray(out4.travelled_m), rtol=1e-4, atol=1e-4)
    return scope, out.getvalue(), {k: np.concatenate(v) for k, v in per_episode.items()}, first


def test_the_readme_example_runs_and_reports_the_metrics(readme):
    scope, printed, res, first = readme
    m = scope["m"]
    assert m.success.shape == (4,) and m.spl.shape == (4,)
    assert float(m.success.mean()) >= 0.75 and float(m.spl.min()) >= 0.0
    assert re.fullmatch(r"SR \d\.\d\d, SPL \d\.\d\d\n", printed)
    # On every validation episode the oracle follows the geodesic field to nearly every goal, on short paths.
    success, spl = res["success"], res["spl"]
    assert success.mean() >= 0.9, success
    assert spl[success].mean() > 0.6
    # The first four in another order: each environment's path is its own, to the bit (the
    # per-environment keys stay with the positions, but with noise off nothing depends on them).
    # A batch of one is another XLA program whose contact solver rounds differently (measured
    # up to 2.4e-4 rad of heading), so it is not compared.
    episodes, houses, cfg, run = (scope[k] for k in ("episodes", "houses", "cfg", "run"))
    order = np.array([2, 0, 3, 1])
    part = [episodes[i] for i in order]
    scenes, starts, fields, _ = batch_inputs(part, houses, cfg, scope["fields"].shape[1:])
    again = run(scenes, starts, SimParams(jnp.zeros(4), jnp.zeros(4)), OracleInputs(fields, starts), jax.random.key(0))
    back = np.argsort(order)
    np.testing.assert_array_equal(np.asarray(again.poses)[:, back], np.asarray(first.poses))
    np.testing.assert_array_equal(np.asarray(again.actions)[:, back], np.asarray(first.actions))
    np.testing.assert_array_equal(np.asarray(again.stop_step)[back], np.asarray(first.stop_step))


def test_run_episodes_keeps_batches_and_order(readme):
    """``ovgjax.eval.run_episodes`` on six of the example's episodes, four at a
    time (the second batch padded), with the example's policy, simulator and
    field shape (so the example's compiled program, from the cache): each
    episode's results are those of the example's own batches, in order, and
    after each batch the results so far are a prefix of the final ones."""
    from ovgjax.eval import run_episodes
    from ovgjax.nav import make_oracle_policy

    scope, _, want, _ = readme
    episodes, houses, cfg = scope["episodes"][:6], scope["houses"], scope["cfg"]
    prefixes = []
    res = run_episodes(
        episodes,
        houses,
        cfg,
        lambda t: make_oracle_policy(t.origin_xy, t.cell_size_m, cfg.camera),
        lambda eps, starts, fields, rows: OracleInputs(fields, starts),
        max_steps=150,
        batch=4,
        shape=scope["fields"].shape[1:],
        each_batch=prefixes.append,
    )
    for k in ("called_stop", "final_dist_m", "travelled_m", "stop_step"):
        np.testing.assert_array_equal(res[k], want[k][:6], k)
    assert res["goal"].tolist() == [e.goal_category for e in episodes]
    np.testing.assert_array_equal(res["shortest_m"], np.float32([e.geodesic_distance_m for e in episodes]))
    assert [len(p["goal"]) for p in prefixes] == [4, 6]
    for p in prefixes:
        for k, v in p.items():
            np.testing.assert_array_equal(v, res[k][: len(v)])


def test_a_program_too_large_for_the_free_memory_is_refused_before_it_runs(readme, monkeypatch):
    """``run_batches`` compiles the rollout before its first batch and refuses
    it (``ProgramTooLarge``) where XLA's figure for its arrays exceeds the free
    memory: nothing runs, and the message gives the figure and how many
    environments would fit. With enough memory the compiled program gives the
    example's own results. (The example's program: nothing compiles again.)"""
    from ovgjax.rollout import ProgramTooLarge, batches, program_bytes, run_batches

    scope, _, _, first = readme
    episodes, houses, cfg, run = (scope[k] for k in ("episodes", "houses", "cfg", "run"))
    shape = scope["fields"].shape[1:]
    scenes, starts, fields, _ = batch_inputs(episodes[:4], houses, cfg, shape)
    inputs = OracleInputs(fields, starts)
    needed = program_bytes(
        run.lower(scenes, starts, SimParams(jnp.zeros(4), jnp.zeros(4)), inputs, jax.random.key(0)).compile()
    )
    nbytes = lambda tree: sum(x.nbytes for x in jax.tree_util.tree_leaves(tree))
    # The figure holds the batch's inputs, its outputs and the work between them.
    assert needed > nbytes((scenes, starts, inputs)) + nbytes(first)
    make_inputs = lambda eps, starts, fields, rows: OracleInputs(fields, starts)
    monkeypatch.setattr(batches, "device_memory_bytes", lambda: needed - 1)
    with pytest.raises(ProgramTooLarge) as err:
        next(run_batches(run, episodes[:6], houses, cfg, make_inputs, 4, shape))
    assert (err.value.needed, err.value.fits) == (needed, 3)
    assert f"{batches.size_text(needed)} of arrays" in str(err.value) and "about 3 fit a batch" in str(err.value)
    monkeypatch.setattr(batches, "device_memory_bytes", lambda: needed)
    got = next(run_batches(run, episodes[:4], houses, cfg, make_inputs, 4, shape)).out
    np.testing.assert_array_equal(np.asarray(got.poses), np.asarray(first.poses))
    np.testing.assert_array_equal(np.asarray(got.stop_step), np.asarray(first.stop_step))
