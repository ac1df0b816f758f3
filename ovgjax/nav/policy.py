"""The policy interface every agent of ovgjax implements.

A policy is a pair of pure functions closed over its static settings:

    pstate = policy.init(inputs, key)                 # per episode
    pstate, action = policy.act(pstate, obs, key)     # per step

``inputs`` is a pytree of per-episode arrays (the goal, the start pose, an
oracle field, ...); ``obs`` is the simulator's ``Observation``. Both are
vmapped over environments by the rollout.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple


class Policy(NamedTuple):
    """``init(inputs, key) -> pstate`` and ``act(pstate, obs, key) -> (pstate, action)``."""

    init: Callable[[Any, Any], Any]
    act: Callable[[Any, Any, Any], tuple[Any, Any]]
