"""World <-> grid transform and rasterisation of box footprints (host, numpy).

Grid conventions (shared with ``ovgjax.kernels.planner``): ``grid[row, col]``;
column = +x, row = +y; cell (row, col) covers
``[ox + col * c, ox + (col + 1) * c) x [oy + row * c, oy + (row + 1) * c)``
with ``(ox, oy)`` the origin and ``c`` the cell size in metres.

OpenCV is imported inside the functions that use it, so code that only needs
scene arrays (the simulator on a GPU machine) does not require it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ovgjax.geometry import rotate

_SHIFT = 4  # fixed-point bits for sub-cell polygon corners in cv2.fillPoly


@dataclass(frozen=True)
class GridTransform:
    """Maps world metres to grid cells.

    Attributes:
      origin_xy: (x, y) world position of the grid's corner (row 0, col 0), m.
      cell_size_m: metres per cell.
      shape: (H, W) cells.
    """

    origin_xy: tuple[float, float]
    cell_size_m: float
    shape: tuple[int, int]

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """int[..., 2] (row, col) of the cells holding world points xy[..., 2]."""
        xy = np.asarray(xy, np.float64)
        col = np.floor((xy[..., 0] - self.origin_xy[0]) / self.cell_size_m)
        row = np.floor((xy[..., 1] - self.origin_xy[1]) / self.cell_size_m)
        return np.stack([row, col], axis=-1).astype(np.int64)

    def cell_to_world(self, cell: np.ndarray) -> np.ndarray:
        """float[..., 2] world (x, y) of the centres of cells cell[..., 2]."""
        cell = np.asarray(cell, np.float64)
        x = self.origin_xy[0] + (cell[..., 1] + 0.5) * self.cell_size_m
        y = self.origin_xy[1] + (cell[..., 0] + 0.5) * self.cell_size_m
        return np.stack([x, y], axis=-1)

    def contains(self, cell: np.ndarray) -> np.ndarray:
        """bool[...]: cell[..., 2] lies inside the grid."""
        cell = np.asarray(cell)
        return (
            (cell[..., 0] >= 0) & (cell[..., 0] < self.shape[0]) & (cell[..., 1] >= 0) & (cell[..., 1] < self.shape[1])
        )


def box_corners(centre_xy: np.ndarray, half_xy: np.ndarray, yaw_rad: float) -> np.ndarray:
    """float[4, 2] world corners of a yawed rectangle (counter-clockwise)."""
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.asarray(half_xy)
    return np.asarray(centre_xy) + rotate(local, yaw_rad, np)


def fill_box(
    grid: np.ndarray,
    transform: GridTransform,
    centre_xy: np.ndarray,
    half_xy: np.ndarray,
    yaw_rad: float,
    value: int = 1,
) -> np.ndarray:
    """Write ``value`` into the cells whose centres lie in a yawed rectangle.

    Args:
      grid: uint8/int32[H, W] array, modified in place (and returned).
      transform: the grid's transform; centre_xy, half_xy: metres; yaw_rad:
        rotation of the rectangle about +z.
    """
    import cv2

    corners = box_corners(centre_xy, half_xy, yaw_rad)
    # Continuous cell coordinates with cell centres at integers.
    u = (corners[:, 0] - transform.origin_xy[0]) / transform.cell_size_m - 0.5
    v = (corners[:, 1] - transform.origin_xy[1]) / transform.cell_size_m - 0.5
    pts = np.round(np.stack([u, v], axis=-1) * (1 << _SHIFT)).astype(np.int32)
    if grid.dtype == np.uint8:
        cv2.fillPoly(grid, [pts], int(value), lineType=cv2.LINE_8, shift=_SHIFT)
        return grid
    mask = np.zeros(grid.shape, np.uint8)
    cv2.fillPoly(mask, [pts], 1, lineType=cv2.LINE_8, shift=_SHIFT)
    grid[mask.astype(bool)] = value
    return grid


def distance_to_mask_m(mask: np.ndarray, cell_size_m: float) -> np.ndarray:
    """float32[H, W] Euclidean distance (m) from each cell to the nearest True cell.

    Exact (OpenCV's precise distance transform); +inf everywhere when the mask
    is empty.
    """
    import cv2

    if not mask.any():
        return np.full(mask.shape, np.inf, np.float32)
    d = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return d.astype(np.float32) * cell_size_m


def inflate_free(free: np.ndarray, radius_m: float, cell_size_m: float) -> np.ndarray:
    """bool[H, W] cells whose centre is more than ``radius_m`` from any blocked cell."""
    return distance_to_mask_m(~free, cell_size_m) > radius_m


def components(mask: np.ndarray) -> np.ndarray:
    """int32[H, W] 4-connected component labels of ``mask`` (0 = background)."""
    import cv2

    _, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=4)
    return labels.astype(np.int32)
