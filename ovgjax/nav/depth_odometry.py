"""Depth odometry on the device: the agent's motion from consecutive depth frames.

The agent moves in the plane, so each frame pair gives three numbers
(forward m, left m, yaw rad of the current camera in the previous one's
frame). They are found by point-to-plane ICP with projective association
(as in KinectFusion), restricted to planar motion: every valid point of the
current frame is moved by the estimate, projected into the previous frame,
and paired with the point seen at that pixel; one Gauss-Newton step
minimises the pairs' distances along the previous point's normal. Walls and
box sides (vertical normals' horizontal part) fix the motion; the floor and
table tops (vertical normals) add nothing, as they should.

ICP converges only from near the answer, and one turn's yaw noise alone
reaches 19 deg; so first a handful of headings around the action's nominal
turn are scored at a coarse scale and the best one starts ICP, which then
runs coarse to fine. The action's nominal motion, with the actuation noise's
variance, is a prior (a MAP estimate), so what the depth cannot see (sliding
along one flat wall) stays at the action's value. A pair with too few
correspondences (a view closer than the camera's range) or an estimate no
action can make falls back to the nominal motion, and is counted. Constants:
``config.DepthOdometry``.

Everything is fixed-size array code (no host callback), vmapped over the
batch: it runs where the rest of the loop runs. The OpenCV keypoint
estimator (``ovgjax.nav.odometry``) is its reference in the benchmark
(``ovgjax bench odometry``: drift per metre and fallbacks on the same
episodes).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.config import ACTIONS, ACTUATION_NOISE, DEPTH_ODOMETRY, ActuationNoise, DepthOdometry
from ovgjax.geometry import rotate
from ovgjax.rollout.base import PoseEstimator
from ovgjax.sim.noise import commanded_motion
from ovgjax.sim.render import CameraSpec


class DepthOdometryState(NamedTuple):
    """Estimator state of a batch of B environments.

    Attributes:
      depth: float32[B, H, W] the previous front depth frame (m).
      pose: float32[B, 3] the estimated pose (x m, y m, heading rad).
      moves: int32[B] frame pairs estimated (actions other than stop).
      fallbacks: int32[B] of those, the ones that fell back to the nominal motion.
    """

    depth: jax.Array
    pose: jax.Array
    moves: jax.Array
    fallbacks: jax.Array


def block_depth(depth: jax.Array, camera: CameraSpec, scale: int) -> jax.Array:
    """float32[H/scale, W/scale]: the mean depth of each ``scale x scale``
    block whose readings are all valid, 0 elsewhere. Readings at the range's
    ends are clipped, not measured, and noise's missing readings are 0."""
    h, w = depth.shape
    valid = camera.measured(depth)
    blocks = (h // scale, scale, w // scale, scale)
    total = jnp.where(valid, depth, 0.0)[: blocks[0] * scale, : blocks[2] * scale].reshape(blocks).sum((1, 3))
    count = valid[: blocks[0] * scale, : blocks[2] * scale].reshape(blocks).sum((1, 3))
    return jnp.where(count == scale * scale, total / (scale * scale), 0.0)


def vertex_map(depth: jax.Array, camera: CameraSpec, scale: int) -> tuple[jax.Array, jax.Array]:
    """(points float32[h, w, 3] (forward, left, up) m in the camera's frame,
    valid bool[h, w]) of a block-averaged depth map at ``scale`` (pixel
    centres at half-integers, as the renderer casts them)."""
    h, w = depth.shape
    f = camera.focal_px / scale
    col = jnp.arange(w) + 0.5 - 0.5 * w
    row = jnp.arange(h) + 0.5 - 0.5 * h
    points = jnp.stack([depth, jnp.broadcast_to(-col[None, :] * depth / f, depth.shape), -row[:, None] * depth / f], -1)
    return points, depth > 0


def normal_map(points: jax.Array, valid: jax.Array, cfg: DepthOdometry = DEPTH_ODOMETRY) -> tuple[jax.Array, jax.Array]:
    """(unit normals float32[h, w, 3], valid bool[h, w]) from each point's four
    neighbours; none at the border or across a depth edge."""
    across = points[1:-1, 2:] - points[1:-1, :-2]
    down = points[2:, 1:-1] - points[:-2, 1:-1]
    n = jnp.cross(across, down)
    n = n / jnp.maximum(jnp.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
    ok = valid[1:-1, 2:] & valid[1:-1, :-2] & valid[2:, 1:-1] & valid[:-2, 1:-1] & valid[1:-1, 1:-1]
    jump = jnp.maximum(jnp.abs(across[..., 0]), jnp.abs(down[..., 0]))
    ok &= jump < cfg.edge_m + cfg.edge_per_m * points[1:-1, 1:-1, 0]
    return jnp.pad(n, ((1, 1), (1, 1), (0, 0))), jnp.pad(ok, 1)


def _associate(motion, prev_points, prev_normals, prev_ok, points, ok, focal_px):
    """Move the current frame's points by ``motion`` (forward, left, yaw) into
    the previous frame, project them, and pair each with the previous point
    at that pixel. Returns (moved float32[N, 3], paired float32[N, 3],
    normals float32[N, 3], valid bool[N])."""
    h, w = prev_ok.shape
    p = points.reshape(-1, 3)
    ground = rotate(p[:, :2], motion[2]) + motion[:2]
    moved = jnp.concatenate([ground, p[:, 2:]], -1)
    ahead = jnp.maximum(moved[:, 0], 1e-3)
    col = jnp.floor(-moved[:, 1] * focal_px / ahead + 0.5 * w).astype(jnp.int32)
    row = jnp.floor(-moved[:, 2] * focal_px / ahead + 0.5 * h).astype(jnp.int32)
    inside = (moved[:, 0] > 0.1) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
    col, row = jnp.clip(col, 0, w - 1), jnp.clip(row, 0, h - 1)
    valid = ok.reshape(-1) & inside & prev_ok[row, col]
    return moved, prev_points[row, col], prev_normals[row, col], valid


def _gauss_newton(motion, frames, gate_m, focal_px, prior, prior_info, cfg):
    """One point-to-plane Gauss-Newton step of the planar motion (with the
    prior). Returns (motion float32[3], correspondences int32[])."""
    moved, paired, normals, valid = _associate(motion, *frames, focal_px)
    diff = moved - paired
    residual = jnp.sum(normals * diff, -1)
    valid &= jnp.linalg.norm(diff, axis=-1) < gate_m
    sigma = cfg.sigma_m + cfg.sigma_per_m2 * paired[:, 0] ** 2
    huber = cfg.huber_sigmas * sigma
    weight = jnp.where(valid, cfg.point_weight / sigma**2, 0.0)
    weight *= jnp.where(jnp.abs(residual) < huber, 1.0, huber / jnp.maximum(jnp.abs(residual), 1e-9))
    # d(moved)/d(forward, left, yaw); yaw turns the point about the moved origin.
    lever = moved[:, :2] - motion[:2]
    jac = jnp.stack([normals[:, 0], normals[:, 1], normals[:, 1] * lever[:, 0] - normals[:, 0] * lever[:, 1]], -1)
    hess = (jac * weight[:, None]).T @ jac + prior_info
    grad = (jac * weight[:, None]).T @ residual + prior_info @ (motion - prior)
    return motion - jnp.linalg.solve(hess, grad), valid.sum()


def _search_cost(motion, frames, focal_px, truncate_m):
    """Truncated point-to-plane cost of ``motion`` (unpaired points cost the truncation)."""
    moved, paired, normals, valid = _associate(motion, *frames, focal_px)
    residual = jnp.sum(normals * (moved - paired), -1)
    return jnp.sum(jnp.where(valid, jnp.minimum(residual**2, truncate_m**2), truncate_m**2))


def motion_sigma(action: jax.Array, noise: ActuationNoise = ACTUATION_NOISE) -> jax.Array:
    """float32[3]: the actuation noise's standard deviations of an action (at multiplier 1)."""
    fwd, turn = noise.forward, noise.turn
    var = jnp.where(
        action == ACTIONS.move_forward,
        jnp.array([*fwd.trans_var_m2, fwd.rot_var_rad2]),
        jnp.array([*turn.trans_var_m2, turn.rot_var_rad2]),
    )
    return jnp.sqrt(var).astype(jnp.float32)


def relative_motion(
    depth0: jax.Array, depth1: jax.Array, action: jax.Array, camera: CameraSpec, cfg: DepthOdometry = DEPTH_ODOMETRY
) -> tuple[jax.Array, jax.Array]:
    """The motion between two front depth frames of one environment.

    Args:
      depth0, depth1: float32[H, W] the frames before and after ``action``
        (int32[]); camera: static, the frames' camera.

    Returns:
      (float32[3] forward m, left m, yaw rad of camera 1 in camera 0's frame;
      bool[] the pair fell back to the action's nominal motion). ``stop``
      moves nothing and never falls back.
    """
    prior = commanded_motion(action)
    sigma = motion_sigma(action)
    prior_info = jnp.diag(1.0 / sigma**2)

    def frames(scale):
        points0, ok0 = vertex_map(block_depth(depth0, camera, scale), camera, scale)
        normals0, ok0 = normal_map(points0, ok0, cfg)
        points1, ok1 = vertex_map(block_depth(depth1, camera, scale), camera, scale)
        return (points0, normals0, ok0, points1, ok1), camera.focal_px / scale

    coarse, focal = frames(cfg.search_scale)
    yaws = prior[2] + jnp.linspace(-cfg.search_sigmas, cfg.search_sigmas, cfg.search_count) * sigma[2]
    candidates = jnp.concatenate([jnp.broadcast_to(prior[:2], (cfg.search_count, 2)), yaws[:, None]], -1)
    costs = jax.vmap(lambda m: _search_cost(m, coarse, focal, cfg.search_truncate_m))(candidates)
    motion = candidates[jnp.argmin(costs)]
    paired = jnp.int32(0)
    for scale, gates in cfg.levels:  # static: a few scales of a few iterations
        level, focal = frames(scale)
        for gate in gates:
            motion, paired = _gauss_newton(motion, level, gate, focal, prior, prior_info, cfg)
    off = (motion - prior) / sigma
    # A blocked forward move travels less than commanded, never more.
    low = jnp.where(action == ACTIONS.move_forward, -(prior[0] / sigma[0]) - cfg.gate_sigmas, -cfg.gate_sigmas)
    plausible = jnp.all(off <= cfg.gate_sigmas) & (off[0] >= low) & jnp.all(off[1:] >= -cfg.gate_sigmas)
    good = plausible & (paired >= cfg.min_points) & jnp.all(jnp.isfinite(motion))
    moving = action != ACTIONS.stop
    motion = jnp.where(moving, jnp.where(good, motion, prior), 0.0)
    return motion, moving & ~good


def make_depth_odometry(camera: CameraSpec, cfg: DepthOdometry = DEPTH_ODOMETRY) -> PoseEstimator:
    """A ``PoseEstimator`` for ``make_rollout`` whose state is a
    ``DepthOdometryState``; its ``counts`` gives (moves, fallbacks) int32[B]."""
    pair = jax.vmap(lambda d0, d1, a: relative_motion(d0, d1, a, camera, cfg))

    def init(starts, obs):
        zeros = jnp.zeros(starts.shape[0], jnp.int32)
        return DepthOdometryState(obs.front.depth, starts.astype(jnp.float32), zeros, zeros)

    def update(state, obs, last):
        rel, fell_back = pair(state.depth, obs.front.depth, last)
        pose = state.pose
        new = jnp.concatenate([pose[:, :2] + rotate(rel[:, :2], pose[:, 2]), pose[:, 2:] + rel[:, 2:]], -1)
        moves = state.moves + (last != ACTIONS.stop).astype(jnp.int32)
        return DepthOdometryState(obs.front.depth, new, moves, state.fallbacks + fell_back.astype(jnp.int32)), new

    return PoseEstimator(init, update, counts=lambda s: (s.moves, s.fallbacks))
