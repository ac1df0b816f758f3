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
