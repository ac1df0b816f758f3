"""The next discrete action from a geodesic distance field.

The rule of the FMM planners used in ObjectNav (local and last-mile
navigation):

1. ``stop`` when the distance at the agent's cell is at most the goal radius.
2. Otherwise look at the cells within one forward step (a disc of radius
   ``forward_m`` around the agent) and take the one with the lowest finite
   distance as the short-term target.
3. If the direction to that target lies within +-``tolerance`` (default half a
   turn, 15 degrees) of the heading, ``move_forward``; if it lies further to
   the left (counter-clockwise), ``turn_left``; else ``turn_right``.
4. If no cell of the disc improves on the agent's own cell (the goal cannot be
   reached from here, or the agent stands on a blocked cell), report
   ``reachable = False``; the action is then ``turn_left`` so that a caller that
   ignores the flag keeps looking around rather than stopping.

Grid conventions (shared with ``ovgjax.scene``): ``dist[row, col]``; column =
+x, row = +y; headings are radians counter-clockwise from +x, so the direction
to a cell offset (d_row, d_col) is ``atan2(d_row, d_col)``.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.config import ACTIONS


class PlannerStep(NamedTuple):
    """Output of :func:`fmm_action`.

    Attributes:
      action: int32[] action id (``ovgjax.config.ACTIONS``).
      target_cell: int32[2] (row, col) of the short-term target.
      reachable: bool[] False when the agent is not at the goal and no cell
        in reach lowers the distance.
    """

    action: jax.Array
    target_cell: jax.Array
    reachable: jax.Array


def wrap_angle(angle_rad: jax.Array) -> jax.Array:
    """Wrap radians to [-pi, pi)."""
    return (angle_rad + jnp.pi) % (2.0 * jnp.pi) - jnp.pi


def _reach_cells(cell_size: float, step_m: float) -> int:
    """Radius in cells of the disc the action rule looks at."""
    return max(1, int(math.floor(step_m / cell_size + 1e-6)))


def action_cells(shape: tuple[int, int], agent_cell: jax.Array, cell_size: float, step_m: float = ACTIONS.forward_m):
    """bool[H, W]: the cells :func:`fmm_action` reads for an agent at
    ``agent_cell`` int32[2] (clipped into the grid as it clips it): the
    ``fmm_distance`` ``watch`` of a planner that needs nothing else."""
    r = _reach_cells(cell_size, step_m)
    cell = jnp.clip(jnp.asarray(agent_cell, jnp.int32), 0, jnp.array([shape[0] - 1, shape[1] - 1]))
    rows = jnp.arange(shape[0])[:, None] - cell[0]
    cols = jnp.arange(shape[1])[None, :] - cell[1]
    return (rows**2 + cols**2) <= r * r


@functools.partial(jax.jit, static_argnames=("cell_size", "step_m", "tolerance_rad"))
def fmm_action(
    dist: jax.Array,
    agent_cell: jax.Array,
    heading_rad: jax.Array,
    goal_radius_m: jax.Array | float,
    cell_size: float,
    step_m: float = ACTIONS.forward_m,
    tolerance_rad: float = 0.5 * ACTIONS.turn_rad,
) -> PlannerStep:
    """Next action toward the zero set of ``dist`` (rule in the module doc).

    Args:
      dist: float32[H, W] geodesic distance in metres (+inf = unreachable).
      agent_cell: int32[2] (row, col) of the agent; clipped into the grid.
      heading_rad: float32[] agent heading, radians CCW from +x (= +col).
      goal_radius_m: float32[] stop when ``dist`` at the agent is at most this.
      cell_size: static metres per cell.
      step_m: static look-ahead radius (one forward step), metres.
      tolerance_rad: static half-width of the "go straight" cone, radians.

    Returns:
      PlannerStep (action, target_cell, reachable). Jittable and vmappable.
    """
    dist = jnp.asarray(dist, jnp.float32)
    h, w = dist.shape
    r = _reach_cells(cell_size, step_m)
    offs = jnp.arange(-r, r + 1)
    d_row, d_col = jnp.meshgrid(offs, offs, indexing="ij")
    in_disc = (d_row**2 + d_col**2) <= r * r
    agent_cell = jnp.clip(jnp.asarray(agent_cell, jnp.int32), 0, jnp.array([h - 1, w - 1]))
    rows = agent_cell[0] + d_row
    cols = agent_cell[1] + d_col
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    window = dist[jnp.clip(rows, 0, h - 1), jnp.clip(cols, 0, w - 1)]
    window = jnp.where(in_disc & inside, window, jnp.inf)
    flat = jnp.argmin(window)
    best = window.reshape(-1)[flat]
    here = dist[agent_cell[0], agent_cell[1]]
    reachable = jnp.isfinite(best) & (best < here)
    off = jnp.stack([d_row.reshape(-1)[flat], d_col.reshape(-1)[flat]])
    target = (agent_cell + off).astype(jnp.int32)

    rel = wrap_angle(jnp.arctan2(off[0], off[1]).astype(jnp.float32) - heading_rad)
    steer = jnp.where(
        rel > tolerance_rad,
        ACTIONS.turn_left,
        jnp.where(rel < -tolerance_rad, ACTIONS.turn_right, ACTIONS.move_forward),
    )
    at_goal = here <= goal_radius_m
    action = jnp.where(at_goal, ACTIONS.stop, jnp.where(reachable, steer, ACTIONS.turn_left))
    return PlannerStep(action.astype(jnp.int32), target, reachable | at_goal)
