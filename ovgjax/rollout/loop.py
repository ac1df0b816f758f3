"""The one batched episode loop of ovgjax.

Evaluation, noisy evaluation and data collection are configurations of this
loop (which policy acts, which noise multipliers are on, what is kept), never
copies of it. One ``jax.jit`` holds a ``lax.scan`` over ``max_steps`` steps;
each step observes, lets the policy act and steps the simulator, all vmapped
over environments. An environment that called ``stop`` is frozen (its state
and the policy's stay as they were) until the batch ends.

A policy that splits its step (``Policy.prepare``/``decide``/``finish``)
can be run gated (``decide_share``): the panorama is rendered, and the
policy's ``decide`` run, only for the environments whose decision is due,
gathered into a sub-batch of ``ceil(share * B)`` slots and scattered back. Where more
environments are due than there are slots, the first ones in batch order
are served and the others wait: they stay as they are for that step (no
action, no estimator update) and are counted (``RolloutOutput.waits``).
An environment's random draws are keyed by its own step (the loop's step
less its waits), so waiting only delays its episode: with its waiting steps
left out, it is the ungated episode (cut short where the waits used up
the step budget). With share 1 nothing waits and the rollout equals the
ungated one.

The agent sees the pose its *estimator* gives: ground truth by default, or a
``PoseEstimator`` (visual odometry) that works on the whole batch at once, so
a host-side estimator costs one callback per step, not one per environment.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.config import ACTIONS
from ovgjax.rollout.base import Policy, PoseEstimator
from ovgjax.sim.env import Observation, Sim, SimState, observe_keys


class RolloutOutput(NamedTuple):
    """Result of a batch of B episodes over T = max_steps steps.

    Attributes:
      poses: float32[T + 1, B, 3] ground-truth poses (start first).
      actions: int32[T, B] actions taken (stop repeats once stopped, and
        stands where the environment waited for a decision slot).
      stopped: bool[B] the policy called stop; stop_step: int32[B] actions
        taken before stopping (T if never).
      travelled_m: float32[B] path length; final: the last SimState;
      policy_state: the policy's final state (an OVG for collection);
      est_poses: float32[T + 1, B, 3] the poses the agent was given;
      trace: what ``trace(obs, policy_state)`` returned at each step (leading
        axis T), or None; waits: int32[B] steps the environment waited for a
        decision slot (0 ungated); odometry: (moves int32[B], fallbacks
        int32[B]) of a pose estimator that counts them
        (``PoseEstimator.counts``), else None.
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
    waits: Any = None
    odometry: Any = None


def _select(flag, a, b, passed=frozenset()):
    """``a`` where ``flag`` (per environment), else ``b``; leaves of ``b`` whose
    id is in ``passed`` are taken whole (they equal ``a``'s where flagged)."""

    def pick(x, y):
        if id(y) in passed:
            return y
        return jnp.where(flag.reshape(flag.shape + (1,) * (x.ndim - flag.ndim)), x, y)

    return jax.tree_util.tree_map(pick, a, b)


def decide_slots(batch: int, share: float) -> int:
    """Decision slots of a gated rollout of ``batch`` environments."""
    return max(1, min(batch, math.ceil(share * batch - 1e-9)))


def _gather(tree, idx):
    return jax.tree_util.tree_map(lambda x: x[idx], tree)


def make_rollout(
    sim: Sim,
    policy: Policy,
    max_steps: int,
    pose_estimator: PoseEstimator | None = None,
    trace=None,
    decide_share: float | None = None,
):
    """A jitted ``run(scenes, starts, params, policy_inputs, key) -> RolloutOutput``.

    ``trace(obs, policy_state)`` (batched, optional) picks what to keep of
    every step, for recordings; it sees no panorama when gated.
    ``decide_share``: run the policy gated with decision slots for this share
    of the batch, in (0, 1] (module doc; None, or a policy that does not
    split its step: ungated).

    Args (of ``run``, each with a leading batch axis B):
      scenes: EnvScene; starts: float32[B, 3]; params: SimParams;
      policy_inputs: the policy's per-episode inputs; key: one PRNG key.
    """
    gated = decide_share is not None and policy.decide is not None
    if decide_share is not None and not 0.0 < decide_share <= 1.0:
        raise ValueError(f"decide_share must be in (0, 1], got {decide_share}")

    def act_gated(state, pstate, obs, done, k_pano, k_act):
        """(pstate, action, waiting, passed) with the decision on the due
        environments only; ``passed``: ids of the state's leaves that came
        whole from ``policy.keep`` (``Policy``), equal to ``pstate``'s where
        nothing was decided."""
        b = done.shape[0]
        slots = decide_slots(b, decide_share)
        pre, info = jax.vmap(policy.prepare)(pstate, obs)
        due = info.due & ~done
        served = due & (jnp.cumsum(due) <= slots)
        idx = jnp.nonzero(served, size=slots, fill_value=b)[0]
        take = jnp.minimum(idx, b - 1)  # empty slots compute a copy of the last row, never used
        pano = sim.observe_panorama_batch(_gather(state, take), k_pano[take])
        sub_obs = Observation(_gather(obs.front, take), pano, obs.pose[take])
        sub = jax.vmap(policy.decide)(_gather(pre, take), sub_obs, k_act[take])
        if policy.keep is None:
            base, own = jax.tree_util.tree_map(lambda v: jnp.zeros((b, *v.shape[1:]), v.dtype), sub), set()
        else:
            base, own = jax.vmap(policy.keep)(pstate), {id(x) for x in jax.tree_util.tree_leaves(pstate)}
        decision = jax.tree_util.tree_map(lambda full, v: full.at[idx].set(v, mode="drop"), base, sub)
        leaves = zip(jax.tree_util.tree_leaves(base), jax.tree_util.tree_leaves(decision))
        passed = frozenset(id(d) for k, d in leaves if id(k) in own)
        new_p, action = jax.vmap(policy.finish)(pre, obs, k_act, info, decision)
        return new_p, action, due & ~served, passed

    @jax.jit
    def run(scenes, starts, params, policy_inputs, key) -> RolloutOutput:
        b = starts.shape[0]
        k_init, k_loop = jax.random.split(key)
        state = jax.vmap(sim.reset)(scenes, starts, params)
        pstate = jax.vmap(policy.init)(policy_inputs, jax.random.split(k_init, b))
        done = jnp.zeros(b, bool)
        estate = None
        if pose_estimator is not None:
            obs0 = sim.observe_batch(state, jax.random.split(k_init, b))
            estate = pose_estimator.init(starts.astype(jnp.float32), obs0)

        step_keys = jax.random.split(k_loop, max_steps)
        if gated:
            # Each environment draws by its own step (loop step less its waits),
            # so waiting delays its episode without changing its draws.
            table = jax.vmap(lambda k: jnp.stack([jax.random.split(x, b) for x in jax.random.split(k, 3)]))(step_keys)

        def body(carry, key):
            state, pstate, estate, last, done, stop_step, waits, t = carry
            if gated:
                k_obs, k_act, k_step = jnp.moveaxis(table[t - waits, :, jnp.arange(b)], 1, 0)
                k_front, k_pano = jax.vmap(observe_keys)(k_obs)
                obs = Observation(sim.observe_front_batch(state, k_front), None, state.pose)
            else:
                k_obs, k_act, k_step = (jax.random.split(k, b) for k in jax.random.split(key, 3))
                obs = sim.observe_batch(state, k_obs)
            new_e = estate
            if pose_estimator is not None:
                new_e, est = pose_estimator.update(estate, obs, last)
                obs = obs._replace(pose=est)
            if gated:
                obs_now = obs
                new_p, action, waiting, passed = act_gated(state, pstate, obs, done, k_pano, k_act)
            else:
                new_p, action = jax.vmap(policy.act)(pstate, obs, k_act)
                obs_now, waiting, passed = obs, jnp.zeros(b, bool), frozenset()
            frozen = done | waiting
            if pose_estimator is not None:
                estate = _select(frozen, estate, new_e)
            action = jnp.where(done, ACTIONS.stop, action)
            new_state, _ = jax.vmap(sim.step)(state, action, k_step)
            stopping = ~frozen & (action == ACTIONS.stop)
            state = _select(frozen | stopping, state, new_state)
            pstate = _select(frozen, pstate, new_p, passed)
            stop_step = jnp.where(stopping, t, stop_step)
            last = jnp.where(waiting, last, action)
            waits = waits + waiting.astype(jnp.int32)
            carry = (state, pstate, estate, last, done | stopping, stop_step, waits, t + 1)
            shown = jnp.where(waiting, ACTIONS.stop, action)
            return carry, (state.pose, shown, obs_now.pose, None if trace is None else trace(obs_now, pstate))

        zeros = jnp.zeros(b, jnp.int32)
        init = (state, pstate, estate, zeros, done, jnp.full(b, max_steps, jnp.int32), zeros, jnp.int32(0))
        (state, pstate, estate, last, done, stop_step, waits, _), (poses, actions, seen, traced) = jax.lax.scan(
            body, init, step_keys
        )
        start = starts[None].astype(jnp.float32)
        poses = jnp.concatenate([start, poses])
        # The pose the agent acted on at each step, and the estimate after its last action.
        final_est, odometry = state.pose, None
        if pose_estimator is not None:
            obs = sim.observe_batch(state, jax.random.split(k_init, b))
            # A stopped environment's estimate was frozen where it stopped; stop moves nothing.
            estate, final_est = pose_estimator.update(estate, obs, jnp.where(done, ACTIONS.stop, last))
            if pose_estimator.counts is not None:
                odometry = pose_estimator.counts(estate)
        est = jnp.concatenate([seen, final_est[None]])
        return RolloutOutput(
            poses, actions, done, stop_step, state.travelled_m, state, pstate, est, traced, waits, odometry
        )

    return run
