"""Egocentric local occupancy map from one front depth image (jit, vmap).

The map is a square grid in the agent's frame, centred on the agent: column
= +x (forward), row = +y (left), cell (c0, c0) holds the agent, where
``c0 = map_cells // 2``. Each depth pixel is lifted to a 3-D point; points
between ``min_obstacle_m`` and ``max_obstacle_m`` above the floor are
obstacles. A cell is *free* when it lies inside the camera's horizontal field
of view, within the range that its image column saw unobstructed (the
nearest obstacle of the column, or the farthest floor point seen), and is not
an obstacle cell: the ray-carving of each column, evaluated per cell, so the
map is branchless. Everything else is unknown.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.config import AGENT, GRID
from ovgjax.geometry import rotate
from ovgjax.sim.render import CameraSpec, camera_rays


@dataclass(frozen=True)
class LocalMapSpec:
    """Static settings of the local map.

    Attributes:
      map_cells: side of the square map (cells); cell_size_m: metres per cell.
      min_obstacle_m, max_obstacle_m: height band (above the floor) of points
        that count as obstacles.
    """

    map_cells: int = 64
    cell_size_m: float = GRID.cell_size_m
    min_obstacle_m: float = 0.1
    max_obstacle_m: float = AGENT.height_m + 0.1

    @property
    def centre(self) -> int:
        return self.map_cells // 2


class LocalMap(NamedTuple):
    """An egocentric map. free, occupied: bool[M, M] (agent frame, see module)."""

    free: jax.Array
    occupied: jax.Array


def cell_xy(spec: LocalMapSpec) -> np.ndarray:
    """float32[M, M, 2] agent-frame (x forward, y left) centres of the cells."""
    idx = (np.arange(spec.map_cells) - spec.centre) * spec.cell_size_m
    rows, cols = np.meshgrid(idx, idx, indexing="ij")
    return np.stack([cols, rows], -1).astype(np.float32)


@functools.partial(jax.jit, static_argnames=("camera", "spec"))
def local_map(depth: jax.Array, camera: CameraSpec, spec: LocalMapSpec = LocalMapSpec()) -> LocalMap:
    """The local map of one depth image (the agent at the map's centre, facing +x).

    Args:
      depth: float32[H, W] metres along the optical axis (0 = no reading).
      camera: static camera of the depth image (mounted at its height).
      spec: static map settings.
    """
    return observe(depth, camera, spec, jnp.zeros(3, jnp.float32))


@functools.partial(jax.jit, static_argnames=("camera", "spec"))
def observe(depth: jax.Array, camera: CameraSpec, spec: LocalMapSpec, pose: jax.Array) -> LocalMap:
    """What one depth image shows, in a map frame where the camera stands at ``pose``.

    The map's frame has its origin at the centre cell (column = +x, row =
    +y); ``pose`` float32[3] is the camera's (x, y, heading) in it. Fuse
    several views with :func:`fuse`.
    """
    h, w = camera.height, camera.width
    dirs, cos = camera_rays(camera)
    dirs = dirs.reshape(h, w, 3)
    # Points in the agent frame: depth is along x, so scale each ray by 1/cos.
    rng = depth / cos.reshape(h, w)
    pts = dirs * rng[..., None]
    height = camera.mount_height_m + pts[..., 2]
    ground = jnp.hypot(pts[..., 0], pts[..., 1])
    valid = depth > 0
    obstacle = valid & (height > spec.min_obstacle_m) & (height < spec.max_obstacle_m)
    # Per image column: how far the view is clear.
    nearest_obstacle = jnp.min(jnp.where(obstacle, ground, jnp.inf), axis=0)
    farthest_seen = jnp.max(jnp.where(valid, ground, 0.0), axis=0)
    clear = jnp.minimum(nearest_obstacle, farthest_seen)  # [W]

    # Map cells in the agent frame.
    xy = rotate(jnp.asarray(cell_xy(spec)) - pose[:2], -pose[2])
    # The image column each cell projects to (same pinhole model as the camera).
    f = camera.focal_px
    ahead = xy[..., 0] > 1e-6
    col = jnp.floor(0.5 * w - f * xy[..., 1] / jnp.where(ahead, xy[..., 0], 1.0)).astype(jnp.int32)
    in_fov = ahead & (col >= 0) & (col < w)
    r = jnp.hypot(xy[..., 0], xy[..., 1])
    carved = in_fov & (r < clear[jnp.clip(col, 0, w - 1)])

    m, c0, cs = spec.map_cells, spec.centre, spec.cell_size_m
    world = pose[:2] + rotate(pts[..., :2], pose[2])
    px, py = world[..., 0], world[..., 1]
    oc = jnp.floor(px / cs + 0.5).astype(jnp.int32) + c0
    orow = jnp.floor(py / cs + 0.5).astype(jnp.int32) + c0
    inside = obstacle & (oc >= 0) & (oc < m) & (orow >= 0) & (orow < m)
    flat = jnp.where(inside, orow * m + oc, m * m)  # out-of-map points go to a spill slot
    occupied = jnp.zeros(m * m + 1, bool).at[flat.reshape(-1)].set(True)[: m * m].reshape(m, m)
    return LocalMap(free=carved & ~occupied, occupied=occupied)


def empty(spec: LocalMapSpec) -> LocalMap:
    """A map where nothing has been seen."""
    z = jnp.zeros((spec.map_cells, spec.map_cells), bool)
    return LocalMap(free=z, occupied=z)


def fuse(old: LocalMap, new: LocalMap) -> LocalMap:
    """Accumulate two maps: obstacles stay; a cell is free once seen free and
    never seen occupied."""
    occupied = old.occupied | new.occupied
    return LocalMap(free=(old.free | new.free) & ~occupied, occupied=occupied)


def inflate(occupied: jax.Array, radius_m: float, cell_size_m: float) -> jax.Array:
    """bool[M, M]: cells within ``radius_m`` of an occupied cell (disc dilation)."""
    r = int(math.ceil(radius_m / cell_size_m))
    offs = np.arange(-r, r + 1)
    disc = (offs[:, None] ** 2 + offs[None, :] ** 2) <= (radius_m / cell_size_m) ** 2
    kernel = jnp.asarray(disc, jnp.float32)[None, None]
    out = jax.lax.conv_general_dilated(occupied.astype(jnp.float32)[None, None], kernel, (1, 1), "SAME")
    return out[0, 0] > 0.5


def segment_clear(
    lmap: LocalMap, goal_xy: jax.Array, spec: LocalMapSpec, radius_m: float = AGENT.radius_m, samples: int = 24
) -> jax.Array:
    """bool[]: the straight path from the agent to ``goal_xy`` (agent frame, m)
    runs through free cells at least ``radius_m`` from any obstacle, and the
    cells around its end point are free as well."""
    blocked = inflate(lmap.occupied, radius_m, spec.cell_size_m)
    t = jnp.linspace(0.0, 1.0, samples)
    pts = t[:, None] * goal_xy[None, :]
    cells = jnp.floor(pts / spec.cell_size_m + 0.5).astype(jnp.int32) + spec.centre
    inside = jnp.all((cells >= 0) & (cells < spec.map_cells), axis=1)
    cc = jnp.clip(cells, 0, spec.map_cells - 1)
    # The start cell is where the agent stands: the camera cannot see it.
    ok = lmap.free[cc[:, 1], cc[:, 0]] | (t < 0.25)
    return jnp.all(inside & ok & ~blocked[cc[:, 1], cc[:, 0]])
