"""The interfaces the rollout runs: a policy, a pose estimator, a simulator.

A policy is a pair of pure functions closed over its static settings:

    pstate = policy.init(inputs, key)                 # per episode
    pstate, action = policy.act(pstate, obs, key)     # per step

``inputs`` is a pytree of per-episode arrays (the goal, the start pose, an
oracle field, ...); ``obs`` is the simulator's ``Observation``. Both are
vmapped over environments by the rollout. A pose estimator works on the
whole batch at once; the simulator is ``ovgjax.sim.Sim`` (``make_sim``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from ovgjax.sim.env import Observation, Sim, SimState

__all__ = ["Observation", "Policy", "PoseEstimator", "Sim", "SimState"]


class Policy(NamedTuple):
    """``init(inputs, key) -> pstate`` and ``act(pstate, obs, key) -> (pstate, action)``.

    A policy that decides now and then (OVG-Nav) may also split ``act`` into
    three, so the rollout can run the costly middle one only where a decision
    is due: ``prepare(pstate, obs) -> (pstate, info)`` with ``info.due``
    bool[]; ``decide(pstate, obs, key) -> decision``, the only one that reads
    ``obs.panorama``; ``finish(pstate, obs, key, info, decision) -> (pstate,
    action)``, which reads ``decision`` only where ``info.due``. ``act`` must
    equal ``finish`` after ``decide`` after ``prepare`` with the same key.

    ``keep(pstate) -> decision`` (optional, with the three) is the decision of
    an environment that has none this step; the rollout writes the computed
    decisions into it, row by row, in place of zeros. A decision leaf that
    ``keep`` takes from ``pstate`` (OVG-Nav's graph, the largest array of its
    state) may go into ``finish``'s state as it is, whether or not a decision
    was due: where none was computed it is ``pstate``'s own, so the rollout
    neither zero-fills nor selects it and the graph is only ever written in
    the rows that decided.
    """

    init: Callable[[Any, Any], Any]
    act: Callable[[Any, Any, Any], tuple[Any, Any]]
    prepare: Callable[[Any, Any], tuple[Any, Any]] | None = None
    decide: Callable[[Any, Any, Any], Any] | None = None
    finish: Callable[[Any, Any, Any, Any, Any], tuple[Any, Any]] | None = None
    keep: Callable[[Any], Any] | None = None


class PoseEstimator(NamedTuple):
    """Batched pose estimation for the agent.

    ``init(starts float32[B, 3], obs) -> estate`` and
    ``update(estate, obs, last_action int32[B]) -> (estate, pose float32[B, 3])``
    where ``obs`` is the batch's Observation (leading axis B) and the pose is
    in world coordinates (the estimate accumulated from the start pose).
    An estimator that runs on the device may also give ``counts(estate) ->
    (moves int32[B], fallbacks int32[B])``: the frame pairs it estimated and
    how many of them fell back to the action's nominal motion (the rollout
    returns them as ``RolloutOutput.odometry``).
    """

    init: Callable[[Any, Any], Any]
    update: Callable[[Any, Any, Any], tuple[Any, Any]]
    counts: Callable[[Any], tuple[Any, Any]] | None = None
