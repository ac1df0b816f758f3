"""A metric-map frontier explorer: the baseline that trusts its pose.

It integrates front depth into one occupancy map of the whole episode,
anchored at the start and placed by the estimated pose, and always heads for
the nearest frontier (a free cell next to unknown space): FMM seeded with
every frontier cell, greedy action on the field. When the detector sees the
goal it heads for the goal point on the same map and stops within reach.
Pose errors smear this map (walls appear twice, doors close), which is what
the topological OVG avoids by rebuilding its small map for every hop.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ovgjax import geometry
from ovgjax.config import ACTIONS, AGENT
from ovgjax.nav.local import plan_to, point_ahead
from ovgjax.ovg.local_map import LocalMap, LocalMapSpec, cell_xy, empty, fuse, observe
from ovgjax.perception.detector import DetectorSpec, Sightings, confirm, detect_goal, no_sightings
from ovgjax.rollout.base import Policy
from ovgjax.sim.render import CameraSpec


@dataclass(frozen=True)
class FrontierSpec:
    """map: the episode's map (default 200 cells of 15 cm, 30 m square centred
    on the start); goal_reach_m: stop this close to the goal point;
    min_frontier_m: frontier cells nearer than this to the agent are ignored
    (it stands on them and they do not clear); fmm_iters: static FMM budget."""

    map: LocalMapSpec = field(default_factory=lambda: LocalMapSpec(map_cells=200, cell_size_m=0.15))
    inflate_m: float = AGENT.radius_m
    goal_reach_m: float = 0.6
    min_frontier_m: float = 0.5

    @property
    def fmm_iters(self) -> int:
        return int(1.5 * 1.5 * self.map.map_cells + 8)


class FrontierState(NamedTuple):
    """inputs (``ovgjax.nav.ovgnav.NavInputs``); nav_map: the episode's map;
    last_mile: bool[]; goal_xy: float32[2] goal point (start frame); t: int32[];
    detections: the places the detector reported (its consistency rule)."""

    inputs: object
    nav_map: LocalMap
    last_mile: jax.Array
    goal_xy: jax.Array
    t: jax.Array
    detections: Sightings


def frontiers(nav_map: LocalMap) -> jax.Array:
    """bool[M, M]: free cells with an unknown 4-neighbour."""
    unknown = ~nav_map.free & ~nav_map.occupied
    pad = jnp.pad(unknown, 1)
    near = pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:]
    return nav_map.free & near


def make_frontier_policy(
    camera: CameraSpec, spec: FrontierSpec = FrontierSpec(), detector: DetectorSpec = DetectorSpec()
) -> Policy:
    """The frontier explorer (same detector and stop rule as OVG-Nav's last mile)."""
    det_kw = detector.frame_kw()
    cells = jnp.asarray(cell_xy(spec.map))

    def init(inputs, key):
        return FrontierState(
            inputs, empty(spec.map), jnp.bool_(False), jnp.zeros(2, jnp.float32), jnp.int32(0), no_sightings()
        )

    def act(s: FrontierState, obs, key):
        xy, heading = geometry.world_to_start_frame(obs.pose, s.inputs.start)
        pose = jnp.concatenate([xy, heading[None]])
        nav_map = fuse(s.nav_map, observe(obs.front.depth, camera, spec.map, pose))
        det = detect_goal(obs.front, s.inputs.goal, camera, key, **det_kw)
        point = point_ahead(xy, heading, det.point)
        places, seen = confirm(s.detections, det.found, point, detector)
        last_mile = s.last_mile | seen
        goal_xy = jnp.where(seen, point, s.goal_xy)
        far = jnp.linalg.norm(cells - xy, axis=-1) >= spec.min_frontier_m
        front = frontiers(nav_map) & far
        near_goal = jnp.linalg.norm(cells - goal_xy, axis=-1) <= spec.goal_reach_m
        goal_cells = jnp.where(last_mile, near_goal, front)
        plan = plan_to(nav_map, spec.map, spec.inflate_m, spec.fmm_iters, pose, goal_cells)
        arrived = last_mile & (plan.at_target | (jnp.linalg.norm(xy - goal_xy) <= spec.goal_reach_m))
        # Nothing left to explore (or no way to it): stop where it is.
        stop = arrived | (~last_mile & ~plan.reachable & ~jnp.any(front))
        action = jnp.where(stop, ACTIONS.stop, plan.action)
        return FrontierState(s.inputs, nav_map, last_mile, goal_xy, s.t + 1, places), action.astype(jnp.int32)

    return Policy(init, act)
