"""The one batched episode loop of ovgjax.

Evaluation, noisy evaluation and data collection are configurations of this
loop (which policy acts, which noise multipliers are on, what is kept), never
copies of it. One ``jax.jit`` holds a ``lax.scan`` over ``max_steps`` steps;
each step observes, lets the policy act and steps the simulator, all vmapped
over environments. An environment that called ``stop`` is frozen (its state
and the policy's stay as they were) until the batch ends.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.config import ACTIONS
from ovgjax.nav.policy import Policy
from ovgjax.sim.env import Sim, SimState


class RolloutOutput(NamedTuple):
    """Result of a batch of B episodes over T = max_steps steps.

    Attributes:
      poses: float32[T + 1, B, 3] ground-truth poses (start first).
      actions: int32[T, B] actions taken (stop repeats once stopped).
      stopped: bool[B] the policy called stop; stop_step: int32[B] actions
        taken before stopping (T if never).
      travelled_m: float32[B] path length; final: the last SimState;
      policy_state: the policy's final state (an OVG for collection).
    """

    poses: jax.Array
    actions: jax.Array
    stopped: jax.Array
    stop_step: jax.Array
    travelled_m: jax.Array
    final: SimState
    policy_state: Any


def _select(flag, new, old):
    return jax.tree_util.tree_map(lambda a, b: jnp.where(flag.reshape(flag.shape + (1,) * (a.ndim - flag.ndim)), a, b),
                                  new, old)


def make_rollout(sim: Sim, policy: Policy, max_steps: int):
    """A jitted ``run(scenes, starts, params, policy_inputs, key) -> RolloutOutput``.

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

        def body(carry, key):
            state, pstate, done, stop_step, t = carry
            k_obs, k_act, k_step = (jax.random.split(k, b) for k in jax.random.split(key, 3))
            obs = jax.vmap(sim.observe)(state, k_obs)
            new_p, action = jax.vmap(policy.act)(pstate, obs, k_act)
            action = jnp.where(done, ACTIONS.stop, action)
            new_state, _ = jax.vmap(sim.step)(state, action, k_step)
            stopping = ~done & (action == ACTIONS.stop)
            state = _select(done | stopping, state, new_state)
            pstate = _select(done, pstate, new_p)
            stop_step = jnp.where(stopping, t, stop_step)
            return (state, pstate, done | stopping, stop_step, t + 1), (state.pose, action)

        init = (state, pstate, done, jnp.full(b, max_steps, jnp.int32), jnp.int32(0))
        (state, pstate, done, stop_step, _), (poses, actions) = jax.lax.scan(
            body, init, jax.random.split(k_loop, max_steps))
        poses = jnp.concatenate([starts[None].astype(jnp.float32), poses])
        return RolloutOutput(poses, actions, done, stop_step, state.travelled_m, state, pstate)

    return run
