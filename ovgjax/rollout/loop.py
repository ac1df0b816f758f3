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

import functools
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
    every step, for recordings; gated, its ``obs.panorama`` holds the
    panorama rendered for an environment's decision at that step, zeros
    where none was.
    ``decide_share``: run the policy gated with decision slots for this share
    of the batch, in (0, 1] (module doc; None, or a policy that does not
    split its step: ungated).

    Args (of ``run``, each with a leading batch axis B):
      scenes: EnvScene; starts: float32[B, 3]; params: SimParams;
      policy_inputs: the policy's per-episode inputs; key: one PRNG key.
    """
    if decide_share is not None and not 0.0 < decide_share <= 1.0:
        raise ValueError(f"decide_share must be in (0, 1], got {decide_share}")
    return jax.jit(_Stages(sim, policy, max_steps, pose_estimator, trace, decide_share).run)


class _SimSide(NamedTuple):
    """The loop's simulator side between steps (leading axis B but ``t``)."""

    state: SimState
    done: jax.Array  # bool[B] stopped
    stop_step: jax.Array  # int32[B] the step of the stop (max_steps if none)
    t: jax.Array  # int32[] the loop's step


class _AgentSide(NamedTuple):
    """The loop's agent side between steps (leading axis B)."""

    pstate: Any
    estate: Any  # the pose estimator's state (None without one)
    last: jax.Array  # int32[B] the action taken last (the estimator's input)
    waits: jax.Array  # int32[B] steps spent waiting for a decision slot


class _StepKeys(NamedTuple):
    """One step's PRNG keys, per environment (leading axis B)."""

    pano: jax.Array
    act: jax.Array
    step: jax.Array


# -- the simulator's stages: they read the simulator and the batch alone -------


def _sim_start(sim: Sim, gated: bool, max_steps: int, scenes, starts, params, key):
    """(_SimSide at the start, k_init, the step keys: [T] keys, or gated
    [T, 3, B] tables drawn by each environment's own step)."""
    b = starts.shape[0]
    k_init, k_loop = jax.random.split(key)
    state = jax.vmap(sim.reset)(scenes, starts, params)
    # Step t's key is folded from t, so a rollout's first steps draw the same
    # whatever its length (a split's keys depend on their count).
    step_keys = jax.vmap(functools.partial(jax.random.fold_in, k_loop))(jnp.arange(max_steps))
    if gated:
        # Each environment draws by its own step (loop step less its waits),
        # so waiting delays its episode without changing its draws.
        step_keys = jax.vmap(lambda k: _split_3_by(k, b))(step_keys)
    s = _SimSide(state, jnp.zeros(b, bool), jnp.full(b, max_steps, jnp.int32), jnp.int32(0))
    return s, k_init, step_keys


def _split_3_by(key, b: int) -> jax.Array:
    """[3, b] keys (observation, action, step for each of b environments) from
    one split: XLA:CPU compiles each split's threefry hash on its own, and three
    nested splits took 4x the compile."""
    return jax.random.split(key, 3 * b).reshape(3, b)


def _observe(sim: Sim, gated: bool, s: _SimSide, waits, step_keys):
    """Stage 1: (Observation, the step's keys); gated, the front view alone."""
    b = s.done.shape[0]
    if gated:
        k_obs, k_act, k_step = jnp.moveaxis(step_keys[s.t - waits, :, jnp.arange(b)], 1, 0)
        k_front, k_pano = jax.vmap(observe_keys)(k_obs)
        obs = Observation(sim.observe_front_batch(s.state, k_front), None, s.state.pose)
    else:
        k_obs, k_act, k_step = _split_3_by(step_keys[s.t], b)
        obs, k_pano = sim.observe_batch(s.state, k_obs), k_obs
    return obs, _StepKeys(k_pano, k_act, k_step)


def _panorama(sim: Sim, state: SimState, k_pano, take):
    """Stage 2b, gated: the panoramas of the served environments (rows ``take``)."""
    return sim.observe_panorama_batch(_gather(state, take), k_pano[take])


def _advance(sim: Sim, s: _SimSide, action, waiting, k_step):
    """Stage 3: the simulator's step; an environment that stops now or has
    stopped, or waits, keeps its state. (_SimSide one step on, the pose)."""
    frozen = s.done | waiting
    new_state, _ = jax.vmap(sim.step)(s.state, action, k_step)
    stopping = ~frozen & (action == ACTIONS.stop)
    state = _select(frozen | stopping, s.state, new_state)
    s = _SimSide(state, s.done | stopping, jnp.where(stopping, s.t, s.stop_step), s.t + 1)
    return s, state.pose


class _Stages:
    """The rollout's step as named stages, run in one ``lax.scan`` (``run``):

    1. ``_observe`` (simulator): the step's keys and the front view (with the
       panorama where ungated);
    2. the policy (with the estimator): ``policy_step`` estimates the pose and
       acts; gated, ``policy_prepare`` picks the environments served a
       decision, the simulator renders their panoramas (``_panorama``) and
       ``policy_finish`` decides for them and acts for all;
    3. ``_advance`` (simulator): the simulator's step and the stops.
    """

    def __init__(self, sim, policy, max_steps, pose_estimator, trace, decide_share):
        self.sim, self.policy, self.max_steps = sim, policy, max_steps
        self.estimator, self.trace = pose_estimator, trace
        self.gated = decide_share is not None and policy.decide is not None
        self.share = decide_share

    # -- the policy's stages ----------------------------------------------------

    def policy_start(self, starts, policy_inputs, k_init, obs0) -> _AgentSide:
        b = starts.shape[0]
        pstate = jax.vmap(self.policy.init)(policy_inputs, jax.random.split(k_init, b))
        estate = None if self.estimator is None else self.estimator.init(starts.astype(jnp.float32), obs0)
        zeros = jnp.zeros(b, jnp.int32)
        return _AgentSide(pstate, estate, zeros, zeros)

    def _estimate(self, a: _AgentSide, obs):
        if self.estimator is None:
            return None, obs
        new_e, est = self.estimator.update(a.estate, obs, a.last)
        return new_e, obs._replace(pose=est)

    def policy_step(self, a: _AgentSide, done, obs, keys: _StepKeys):
        """Stage 2, ungated: the estimate, then ``act`` for every environment."""
        new_e, obs = self._estimate(a, obs)
        new_p, action = jax.vmap(self.policy.act)(a.pstate, obs, keys.act)
        return self._finish(a, done, obs, new_e, new_p, action, jnp.zeros_like(done), frozenset())

    def policy_prepare(self, a: _AgentSide, done, obs):
        """Stage 2a, gated: (the estimator's new state, obs with the estimate,
        prepare's state and info, waiting, the slots' row ids ``idx`` (B where
        empty) and ``take`` (clipped to a row))."""
        b = done.shape[0]
        new_e, obs = self._estimate(a, obs)
        slots = decide_slots(b, self.share)
        pre, info = jax.vmap(self.policy.prepare)(a.pstate, obs)
        due = info.due & ~done
        served = due & (jnp.cumsum(due) <= slots)
        idx = jnp.nonzero(served, size=slots, fill_value=b)[0]
        take = jnp.minimum(idx, b - 1)  # empty slots compute a copy of the last row, never used
        return (new_e, obs, pre, info, due & ~served, idx), take

    def policy_finish(self, a: _AgentSide, done, prepared, take, pano, keys: _StepKeys):
        """Stage 2c, gated: the decision of the served environments, then the
        action of every one."""
        new_e, obs, pre, info, waiting, idx = prepared
        b = done.shape[0]
        sub_obs = Observation(_gather(obs.front, take), pano, obs.pose[take])
        sub = jax.vmap(self.policy.decide)(_gather(pre, take), sub_obs, keys.act[take])
        if self.policy.keep is None:
            base, own = jax.tree_util.tree_map(lambda v: jnp.zeros((b, *v.shape[1:]), v.dtype), sub), set()
        else:
            base, own = jax.vmap(self.policy.keep)(a.pstate), {id(x) for x in jax.tree_util.tree_leaves(a.pstate)}
        decision = jax.tree_util.tree_map(lambda full, v: full.at[idx].set(v, mode="drop"), base, sub)
        leaves = zip(jax.tree_util.tree_leaves(base), jax.tree_util.tree_leaves(decision))
        # Leaves that came whole from ``keep`` equal pstate's where nothing was
        # decided (``Policy``): they are not selected again.
        passed = frozenset(id(d) for k, d in leaves if id(k) in own)
        new_p, action = jax.vmap(self.policy.finish)(pre, obs, keys.act, info, decision)
        traced_obs = None
        if self.trace is not None:  # the served rows' panoramas, zeros elsewhere
            full = lambda v: jnp.zeros((b, *v.shape[1:]), v.dtype).at[idx].set(v, mode="drop")  # noqa: E731
            traced_obs = obs._replace(panorama=jax.tree_util.tree_map(full, pano))
        return self._finish(a, done, obs, new_e, new_p, action, waiting, passed, traced_obs)

    def _finish(self, a: _AgentSide, done, obs, new_e, new_p, action, waiting, passed, traced_obs=None):
        """(the agent side one step on, the action, waiting, what the step
        shows: the action, the pose the agent was given, the trace). Stopped
        and waiting environments keep their states."""
        frozen = done | waiting
        estate = a.estate if self.estimator is None else _select(frozen, a.estate, new_e)
        action = jnp.where(done, ACTIONS.stop, action)
        pstate = _select(frozen, a.pstate, new_p, passed)
        a = _AgentSide(pstate, estate, jnp.where(waiting, a.last, action), a.waits + waiting.astype(jnp.int32))
        shown = jnp.where(waiting, ACTIONS.stop, action)
        traced = None if self.trace is None else self.trace(obs if traced_obs is None else traced_obs, pstate)
        return a, action, waiting, (shown, obs.pose, traced)

    def estimate_end(self, a: _AgentSide, done, state: SimState, obs):
        """The estimate after the last action, and the estimator's counts."""
        if self.estimator is None:
            return state.pose, None
        # A stopped environment's estimate was frozen where it stopped; stop moves nothing.
        estate, final_est = self.estimator.update(a.estate, obs, jnp.where(done, ACTIONS.stop, a.last))
        return final_est, None if self.estimator.counts is None else self.estimator.counts(estate)

    def run(self, scenes, starts, params, policy_inputs, key) -> RolloutOutput:
        sim, gated = self.sim, self.gated
        s, k_init, step_keys = _sim_start(sim, gated, self.max_steps, scenes, starts, params, key)
        end_keys = jax.random.split(k_init, starts.shape[0])
        obs0 = None if self.estimator is None else sim.observe_batch(s.state, end_keys)
        a = self.policy_start(starts, policy_inputs, k_init, obs0)

        def body(sides, _):
            s, a = sides
            obs, keys = _observe(sim, gated, s, a.waits, step_keys)
            if gated:
                prepared, take = self.policy_prepare(a, s.done, obs)
                pano = _panorama(sim, s.state, keys.pano, take)
                a, action, waiting, shown = self.policy_finish(a, s.done, prepared, take, pano, keys)
            else:
                a, action, waiting, shown = self.policy_step(a, s.done, obs, keys)
            s, pose = _advance(sim, s, action, waiting, keys.step)
            return (s, a), (pose, *shown)

        (s, a), (poses, actions, seen, traced) = jax.lax.scan(body, (s, a), None, length=self.max_steps)
        obs = None if self.estimator is None else sim.observe_batch(s.state, end_keys)
        final_est, odometry = self.estimate_end(a, s.done, s.state, obs)
        return _output(starts, s, a, poses, actions, seen, final_est, traced, odometry)


def _output(starts, s: _SimSide, a: _AgentSide, poses, actions, seen, final_est, traced, odometry) -> RolloutOutput:
    start = starts[None].astype(jnp.float32)
    return RolloutOutput(
        jnp.concatenate([start, poses]),
        actions,
        s.done,
        s.stop_step,
        s.state.travelled_m,
        s.state,
        a.pstate,
        jnp.concatenate([seen, final_est[None]]),
        traced,
        a.waits,
        odometry,
    )
