"""Local and last-mile navigation: FMM on a short-lived occupancy map.

A *navigation map* is an :class:`~ovgjax.ovg.local_map.LocalMap` whose frame
is the start frame shifted to an anchor point (the place where the hop, or
the last mile, began); front depth is fused into it every step from the
estimated pose. To move toward a target point the planner inflates the
obstacles by the agent's radius (unknown space counts as free), seeds FMM
with the free cells within ``radius`` of the target, and takes the action
rule of :func:`ovgjax.kernels.fmm_action` at the agent's cell.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.config import ACTIONS, AGENT
from ovgjax.geometry import rotate
from ovgjax.kernels import action_cells, fmm_action, fmm_distance
from ovgjax.ovg.local_map import LocalMap, LocalMapSpec, cell_xy, inflate


@dataclass(frozen=True)
class NavSpec:
    """Static settings of local and last-mile navigation.

    Attributes:
      map: the navigation map (default 96 cells of 10 cm: 9.6 m square, room
        for a 1 m hop with detours and for the way round to a goal seen up
        to 3 m away).
      inflate_m: obstacle inflation (the agent's radius).
      reach_m: a subgoal is reached within this distance.
      goal_reach_m: last mile: stop within this distance of the goal point.
      hop_max_steps: steps before a hop is given up and its node marked
        unreachable; stuck_max_steps: consecutive steps without a path
        before the same.
      last_mile_max_steps: steps before the last mile is given up.
      fmm_iters: static FMM budget on the map (ends early at convergence).
    """

    map: LocalMapSpec = field(default_factory=lambda: LocalMapSpec(map_cells=96, cell_size_m=0.1))
    inflate_m: float = AGENT.radius_m
    reach_m: float = 0.3
    goal_reach_m: float = 0.6
    hop_max_steps: int = 40
    stuck_max_steps: int = 6
    last_mile_max_steps: int = 80

    @property
    def fmm_iters(self) -> int:
        # A path round obstacles in the map is at most about twice its side.
        return int(1.5 * 2 * self.map.map_cells + 8)


class PlanStep(NamedTuple):
    """action int32[]; at_target bool[] (the agent is within radius of the
    target); reachable bool[] (a path exists and the action follows it);
    dist_m float32[] geodesic distance left on the map."""

    action: jax.Array
    at_target: jax.Array
    reachable: jax.Array
    dist_m: jax.Array


def plan_step(nav_map: LocalMap, spec: NavSpec, pose: jax.Array, target: jax.Array, radius_m: jax.Array) -> PlanStep:
    """Next action toward ``target`` float32[2] (map frame, m) for an agent at
    ``pose`` float32[3] (map frame); ``radius_m`` float32[] around the target
    counts as arrived."""
    xy = jnp.asarray(cell_xy(spec.map))
    near_target = jnp.linalg.norm(xy - target, axis=-1) <= radius_m
    step = plan_to(nav_map, spec.map, spec.inflate_m, spec.fmm_iters, pose, near_target)
    return step._replace(at_target=step.at_target | (jnp.linalg.norm(pose[:2] - target) <= radius_m))


def plan_to(
    nav_map: LocalMap, map_spec: LocalMapSpec, inflate_m: float, fmm_iters: int, pose: jax.Array, goal_cells: jax.Array
) -> PlanStep:
    """Next action toward the nearest of ``goal_cells`` bool[M, M] (the passable
    ones seed FMM) for an agent at ``pose`` float32[3] (map frame)."""
    cs = map_spec.cell_size_m
    xy = jnp.asarray(cell_xy(map_spec))
    blocked = inflate(nav_map.occupied, inflate_m, cs)
    # The agent's own cells stay passable: it may stand closer to a wall than
    # the inflation after a collision, and must still be able to leave.
    near_agent = jnp.linalg.norm(xy - pose[:2], axis=-1) <= 1.5 * cs
    passable = ~blocked | near_agent
    src = passable & goal_cells
    cell = jnp.floor(pose[:2][::-1] / cs + 0.5).astype(jnp.int32) + map_spec.centre
    # The action reads the field only around the agent: FMM stops once those
    # cells are final (the same field there, in a fraction of the sweeps).
    dist, _ = fmm_distance(passable, src, cs, fmm_iters, watch=action_cells(passable.shape, cell, cs))
    step = fmm_action(dist, cell, pose[2], 0.0, cs)
    inside = jnp.all((cell >= 0) & (cell < map_spec.map_cells))
    here = dist[jnp.clip(cell[0], 0, map_spec.map_cells - 1), jnp.clip(cell[1], 0, map_spec.map_cells - 1)]
    # Arrived when the agent's cell is a seed (what FMM calls the goal); the
    # planner never stops on its own: the caller decides what arriving means.
    at_target = inside & (here <= 0.0)
    action = jnp.where(step.action == ACTIONS.stop, ACTIONS.turn_left, step.action)
    reachable = step.reachable & inside & jnp.any(src)
    return PlanStep(action.astype(jnp.int32), at_target, reachable, jnp.where(inside, here, jnp.inf))


def point_ahead(xy: jax.Array, heading: jax.Array, local: jax.Array) -> jax.Array:
    """Start-frame position of a point given in the agent frame (x forward, y left)."""
    return xy + rotate(local, heading)


__all__ = ["NavSpec", "PlanStep", "plan_step", "plan_to", "point_ahead"]
