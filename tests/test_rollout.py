"""The gated rollout (decision slots served in batch order) and the ObjectNav metrics; the oracle's
batched rollout is checked end to end by the README example's test (tests/test_readme.py)."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ovgjax.config import ACTIONS
from ovgjax.eval import episode_metrics, field_at, mean_ci
from ovgjax.rollout import batch_inputs, make_rollout
from ovgjax.scene import PRESETS, generate_split
from ovgjax.sim import CameraSpec, PhysicsConfig, SimConfig, SimParams, make_sim

CFG = SimConfig(
    camera=CameraSpec(width=32, height=24),
    panorama_view=CameraSpec(width=8, height=12, hfov_deg=30.0),
    render_chunk=64,
    physics=PhysicsConfig(),
)


def test_metrics_equal_hand_computed_values():
    m = episode_metrics(
        called_stop=[True, True, False, True],
        final_dist_m=[0.0, 0.0, 0.0, 2.5],
        shortest_m=[4.0, 3.0, 5.0, 6.0],
        travelled_m=[8.0, 2.9, 7.0, 9.0],
    )
    np.testing.assert_array_equal(m.success, [True, True, False, False])
    # SPL: 4/8, 3/max(2.9, 3) = 1, not stopped -> 0, failed -> 0.
    np.testing.assert_allclose(m.spl, [0.5, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(m.dts_m, [0.0, 0.0, 0.0, 2.5])
    mean, half = mean_ci(np.array([0.0, 1.0, 1.0, 0.0]))
    assert mean == 0.5 and abs(half - 1.96 * np.std([0, 1, 1, 0], ddof=1) / 2) < 1e-12
    field = jnp.arange(12.0).reshape(3, 4)
    assert float(field_at(field, jnp.array([0.26, 0.11]), (0.0, 0.0), 0.1, search_cells=0)) == 6.0
    assert np.isinf(float(field_at(field, jnp.array([5.0, 0.0]), (0.0, 0.0), 0.1)))
    # A base touching a wall can stand in a blocked cell: the nearest navigable one counts.
    walled = field.at[1, 2].set(jnp.inf)
    assert float(field_at(walled, jnp.array([0.26, 0.11]), (0.0, 0.0), 0.1, search_cells=1)) == 1.0


@pytest.fixture(scope="module")
def tiny_val():
    episodes, houses, _ = generate_split(PRESETS["tiny"], "val")
    return episodes, houses


def _batch(episodes, houses):
    return batch_inputs(episodes, houses, CFG)


def _clean(n):
    return SimParams(jnp.zeros(n), jnp.zeros(n))


def test_gated_rollout_serves_deciders_in_batch_order_and_the_rest_wait(tiny_val):
    """Four environments that decide every third step of their own, with two
    decision slots: at step 0 all four are due, the first two are served and
    the others wait one step (no action, pose unchanged), then decide at
    step 1. A decision reads the panorama, rendered only for those served."""
    from ovgjax.rollout import Policy

    episodes, houses = tiny_val
    scenes, starts, _, _ = _batch(episodes[:4], houses)

    def init(inputs, key):
        return {"t": jnp.int32(0), "decisions": jnp.int32(0), "depth": jnp.float32(0.0)}

    class Info(NamedTuple):
        due: jax.Array

    def prepare(ps, obs):
        return ps, Info(ps["t"] % 3 == 0)

    def decide(ps, obs, key):
        return jnp.mean(obs.panorama.depth)

    def finish(ps, obs, key, info, depth):
        due = info.due
        ps = {"t": ps["t"] + 1, "decisions": ps["decisions"] + due, "depth": jnp.where(due, depth, ps["depth"])}
        return ps, jnp.int32(ACTIONS.turn_left)

    def act(ps, obs, key):
        ps, info = prepare(ps, obs)
        return finish(ps, obs, key, info, decide(ps, obs, key))

    policy = Policy(init, act, prepare, decide, finish)
    run = make_rollout(make_sim(CFG), policy, max_steps=7, decide_share=0.5)
    out = run(scenes, starts, _clean(4), jnp.zeros(4), jax.random.key(0))
    np.testing.assert_array_equal(np.asarray(out.waits), [0, 0, 1, 1])
    ps = out.policy_state
    np.testing.assert_array_equal(np.asarray(ps["t"]), [7, 7, 6, 6])
    np.testing.assert_array_equal(np.asarray(ps["decisions"]), [3, 3, 2, 2])  # own steps 0, 3, 6 / 0, 3
    poses, actions = np.asarray(out.poses), np.asarray(out.actions)
    np.testing.assert_array_equal(actions[0], [ACTIONS.turn_left] * 2 + [ACTIONS.stop] * 2)
    np.testing.assert_allclose(poses[1, 2:], poses[0, 2:], atol=1e-6)  # the waiting ones did not move (reset wraps)
    assert np.all(np.abs(poses[1, :2, 2] - poses[0, :2, 2]) > 0.4)  # the served ones turned
    # Each one's last decision saw the panorama from where it stood then: before scan step 6
    # (own step 6) for the first two, before scan step 4 (own step 3) for the others.
    sim = make_sim(CFG)
    at = jnp.asarray(poses[[6, 6, 4, 4], np.arange(4)])
    seen = jax.vmap(
        lambda sc, p: jnp.mean(sim.observe_panorama(sim.reset(sc, p, SimParams.clean()), jax.random.key(0)).depth)
    )
    np.testing.assert_allclose(np.asarray(ps["depth"]), np.asarray(jax.jit(seen)(scenes, at)), rtol=1e-5)
