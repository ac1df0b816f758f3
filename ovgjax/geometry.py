"""Planar geometry shared by every stage: rotating points, moving between
the world frame and an episode's start frame."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def rotate(xy: jax.Array, angle: jax.Array, xp=jnp) -> jax.Array:
    """Points float[..., 2] turned counter-clockwise by ``angle`` (rad, broadcast over the points).

    ``xp`` is the array module: ``jnp`` inside traced code, ``np`` where houses
    are built on the host (float64).
    """
    xy = xp.asarray(xy)
    c, s = xp.cos(angle), xp.sin(angle)
    return xp.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], -1)


def start_frame_to_world(xy: jax.Array, start_pose: jax.Array) -> jax.Array:
    """World (x, y) of points float32[..., 2] given in the start frame.

    Args:
      start_pose: float32[3] world (x, y, heading) of the start frame.
    """
    return start_pose[:2] + rotate(xy, start_pose[2])


def world_to_start_frame(pose: jax.Array, start_pose: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(xy float32[2], heading float32[]) of a world pose float32[3] in the start frame."""
    return rotate(pose[:2] - start_pose[:2], -start_pose[2]), pose[2] - start_pose[2]


def nearest_rect(points: jax.Array, rects: jax.Array, valid: jax.Array | None = None, xp=jnp) -> jax.Array:
    """int[N]: for each point float[N, 2], the rectangle (x0, y0, x1, y1) of
    ``rects`` float[R, 4] that holds it, else the nearest one (a point in a
    wall or a doorway between rooms); ``valid`` bool[R] leaves padding out.
    ``xp`` as in :func:`rotate`."""
    points, rects = xp.asarray(points), xp.asarray(rects)
    x, y = points[:, 0:1], points[:, 1:2]
    dx = xp.maximum(xp.maximum(rects[None, :, 0] - x, 0.0), x - rects[None, :, 2])
    dy = xp.maximum(xp.maximum(rects[None, :, 1] - y, 0.0), y - rects[None, :, 3])
    d = dx * dx + dy * dy
    if valid is not None:
        d = xp.where(xp.asarray(valid)[None, :], d, xp.inf)
    return xp.argmin(d, axis=1)
