"""The FMM action rule: unit cases and a closed-loop run around an obstacle."""

import math

import jax
import numpy as np

from ovgjax.config import ACTIONS
from ovgjax.kernels import fmm_action, fmm_distance

CELL = 0.05


def _open_field(goal=(20, 35)):
    free = np.ones((40, 40), bool)
    src = np.zeros_like(free)
    src[goal] = True
    return np.asarray(fmm_distance(free, src, CELL, 200)[0])


def test_heading_decides_turn_or_forward():
    dist = _open_field()  # goal due +col (east) of the agent at (20, 5)
    cell = np.array([20, 5])
    act = lambda h: int(fmm_action(dist, cell, h, 0.1, CELL).action)
    assert act(0.0) == ACTIONS.move_forward
    assert act(math.radians(10)) == ACTIONS.move_forward
    # Facing +row (90 deg CCW of east): the goal is to the right.
    assert act(math.pi / 2) == ACTIONS.turn_right
    assert act(-math.pi / 2) == ACTIONS.turn_left
    assert act(math.radians(20)) == ACTIONS.turn_right
    assert act(math.radians(-20)) == ACTIONS.turn_left


def test_stop_inside_goal_radius_and_unreachable_flag():
    dist = _open_field()
    step = fmm_action(dist, np.array([20, 33]), 0.0, 0.15, CELL)
    assert int(step.action) == ACTIONS.stop and bool(step.reachable)
    inf = np.full((10, 10), np.inf, np.float32)
    step = fmm_action(inf, np.array([5, 5]), 0.0, 0.15, CELL)
    assert not bool(step.reachable)
    assert int(step.action) == ACTIONS.turn_left


def _rollout(free, dist, pose, goal_radius, steps):
    """Ideal kinematics: forward moves 0.25 m unless it lands on a blocked cell."""
    x, y, th = pose
    visited = []
    for _ in range(steps):
        cell = np.array([int(y / CELL), int(x / CELL)])
        visited.append(tuple(cell))
        a = int(fmm_action(dist, cell, th, goal_radius, CELL).action)
        if a == ACTIONS.stop:
            return True, cell, visited
        if a == ACTIONS.move_forward:
            nx = x + ACTIONS.forward_m * math.cos(th)
            ny = y + ACTIONS.forward_m * math.sin(th)
            if free[int(ny / CELL), int(nx / CELL)]:
                x, y = nx, ny
        else:
            th += ACTIONS.turn_rad * (1 if a == ACTIONS.turn_left else -1)
    return False, cell, visited


def test_reaches_goal_around_obstacle():
    free = np.ones((60, 60), bool)
    free[[0, -1], :] = free[:, [0, -1]] = False
    free[:45, 28:32] = False  # a wall between start and goal, open at rows >= 45
    src = np.zeros_like(free)
    src[10, 50] = True
    dist = np.asarray(fmm_distance(free, src, CELL, 400)[0])
    ok, cell, visited = _rollout(free, dist, (0.5, 0.5, 0.0), 0.15, 200)
    assert ok, f"did not stop; ended at {cell}"
    assert dist[tuple(cell)] <= 0.15
    assert all(free[c] for c in visited)
    # It went around the wall's open end (rows >= 45), not through it.
    assert max(r for r, _ in visited) >= 45


def test_vmap_equals_single():
    dist = _open_field()
    cells = np.array([[20, 5], [5, 5], [35, 30], [20, 34]])
    heads = np.array([0.0, 1.0, -2.0, 0.3], np.float32)
    batched = jax.vmap(fmm_action, in_axes=(None, 0, 0, None, None))(dist, cells, heads, 0.1, CELL)
    for i in range(4):
        one = fmm_action(dist, cells[i], heads[i], 0.1, CELL)
        assert int(batched.action[i]) == int(one.action)
        np.testing.assert_array_equal(np.asarray(batched.target_cell[i]), np.asarray(one.target_cell))
