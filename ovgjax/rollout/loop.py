"""The one batched episode loop of ovgjax.

Evaluation, noisy evaluation and data collection are configurations of this
loop (which policy acts, which noise multipliers are on, what is kept), never
copies of it. One ``jax.jit`` holds a ``lax.scan`` over ``max_steps`` steps;
each step observes, lets the policy act and steps the simulator, all vmapped
over environments. An environment that called ``stop`` is frozen (its state
and the policy's stay as they were) until the batch ends.

The agent sees the pose its *estimator* gives: ground truth by default, or a
``PoseEstimator`` (visual odometry) that works on the whole batch at once, so
a host-side estimator costs one callback per step, not one per environment.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.config import ACTIONS
from ovgjax.rollout.base import Policy, PoseEstimator
from ovgjax.sim.env import Sim, SimState


class RolloutOutput(NamedTuple):
    """Result of a batch of B episodes over T = max_steps steps.

    Attributes:
      poses: float32[T + 1, B, 3] ground-truth poses (start first).
      actions: int32[T, B] actions taken (stop repeats once stopped).
      stopped: bool[B] the policy called stop; stop_step: int32[B] actions
        taken before stopping (T if never).
      travelled_m: float32[B] path length; final: the last SimState;
      policy_state: the policy's final state (an OVG for collection);
      est_poses: float32[T + 1, B, 3] the poses the agent was given;
      trace: what ``trace(obs, policy_state)`` returned at each step (leading
        axis T), or None.
    """

    poses: jax.Array
    actions: jax.Array
    stopped: jax.Array
    stop_step: jax.Array
    travelled_m: jax.Array
    final: SimState
    policy_state: Any
    est_poses: jax.Array
    trace: Any = None


def _select(flag, new, old):
    return jax.tree_util.tree_map(
        lambda a, b: jnp.where(flag.reshape(flag.shape + (1,) * (a.ndim - flag.ndim)), a, b), new, old
    )


def make_rollout(sim: Sim, policy: Policy, max_steps: int, pose_estimator: PoseEstimator | None = None, trace=None):
    """A jitted ``run(scenes, starts, params, policy_inputs, key) -> RolloutOutput``.

    ``trace(obs, policy_state)`` (batched, optional) picks what to keep of
    every step, for recordings.

    Args (of ``run``, each with a leading batch axis B):
      scenes: EnvScene; starts: float32[B, 3]; params: SimParams;
      policy_inputs: the policy's per-episode inputs; key: one PRNG key.
    """

    @jax.jit
    def run(scenes, starts, params, policy_inputs, key) -> RolloutOutput:
        b = starts.shape[0]
        k_init, k_loop = jax.random.split(key)
        state = jax.vmap(sim.reset)(scenes, starts, params)
        pstate = jax.vmap(policy.init)(policy_inputs, jax.random.split(k_init, b))
        done = jnp.zeros(b, bool)
        estate = None
        if pose_estimator is not None:
            obs0 = jax.vmap(sim.observe)(state, jax.random.split(k_init, b))
            estate = pose_estimator.init(starts.astype(jnp.float32), obs0)

        def body(carry, key):
            state, pstate, estate, last, done, stop_step, t = carry
            k_obs, k_act, k_step = (jax.random.split(k, b) for k in jax.random.split(key, 3))
            obs = jax.vmap(sim.observe)(state, k_obs)
            if pose_estimator is not None:
                new_e, est = pose_estimator.update(estate, obs, last)
                estate = _select(done, estate, new_e)
                obs = obs._replace(pose=est)
            new_p, action = jax.vmap(policy.act)(pstate, obs, k_act)
            action = jnp.where(done, ACTIONS.stop, action)
            new_state, _ = jax.vmap(sim.step)(state, action, k_step)
            stopping = ~done & (action == ACTIONS.stop)
            state = _select(done | stopping, state, new_state)
            pstate = _select(done, pstate, new_p)
            stop_step = jnp.where(stopping, t, stop_step)
            carry = (state, pstate, estate, action, done | stopping, stop_step, t + 1)
            return carry, (state.pose, action, obs.pose, None if trace is None else trace(obs, pstate))

        init = (state, pstate, estate, jnp.zeros(b, jnp.int32), done, jnp.full(b, max_steps, jnp.int32), jnp.int32(0))
        (state, pstate, estate, last, done, stop_step, _), (poses, actions, seen, traced) = jax.lax.scan(
            body, init, jax.random.split(k_loop, max_steps)
        )
        start = starts[None].astype(jnp.float32)
        poses = jnp.concatenate([start, poses])
        # The pose the agent acted on at each step, and the estimate after its last action.
        final_est = state.pose
        if pose_estimator is not None:
            obs = jax.vmap(sim.observe)(state, jax.random.split(k_init, b))
            # A stopped environment's estimate was frozen where it stopped; stop moves nothing.
            _, final_est = pose_estimator.update(estate, obs, jnp.where(done, ACTIONS.stop, last))
        est = jnp.concatenate([seen, final_est[None]])
        return RolloutOutput(poses, actions, done, stop_step, state.travelled_m, state, pstate, est, traced)

    return run
