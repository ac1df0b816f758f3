"""Oracle geodesic fields: per goal category, distance to its success region.

The success region of a category is every navigable cell within
``EPISODE.success_distance_m`` (1.0 m, Euclidean) of the footprint of any of
its instances. Its geodesic distance field, solved with the FMM kernel for all
present categories at once (one ``vmap``), gives object values
v = max(1 - d / d_max, 0), SPL's shortest-path lengths and DTS.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ovgjax.config import EPISODE, GOAL_CATEGORIES
from ovgjax.kernels import fmm_distance_adaptive
from ovgjax.scene import raster
from ovgjax.scene.arrays import HouseGrids
from ovgjax.scene.house import House


class GeodesicFields(NamedTuple):
    """Distance fields of one house.

    Attributes:
      categories: int32[C] goal category ids present and reachable, ascending.
      dist: float32[C, H, W] metres to the category's success region; +inf off
        the navigable area and where the region cannot be reached.
      success: bool[C, H, W] success regions.
    """

    categories: np.ndarray
    dist: np.ndarray
    success: np.ndarray

    def field(self, category: int) -> np.ndarray:
        """float32[H, W] distance field of ``category`` (KeyError if absent)."""
        hit = np.flatnonzero(self.categories == category)
        if hit.size == 0:
            raise KeyError(f"goal category {category} ({GOAL_CATEGORIES[category]}) is not in this house")
        return self.dist[hit[0]]


def success_regions(house: House, grids: HouseGrids) -> tuple[np.ndarray, np.ndarray]:
    """(category ids int32[C], success masks bool[C, H, W]) of present goal categories."""
    t = grids.transform
    cats, masks = [], []
    for cat in range(len(GOAL_CATEGORIES)):
        boxes = [b for b in house.objects() if b.class_id == cat]
        if not boxes:
            continue
        fp = np.zeros(t.shape, np.uint8)
        for b in boxes:
            raster.fill_box(fp, t, b.centre[:2], b.half[:2], b.yaw)
        near = raster.distance_to_mask_m(fp.astype(bool), t.cell_size_m) <= EPISODE.success_distance_m
        region = near & grids.navigable
        if region.any():
            cats.append(cat)
            masks.append(region)
    if not cats:
        return np.zeros(0, np.int32), np.zeros((0, *t.shape), bool)
    return np.array(cats, np.int32), np.stack(masks)


def geodesic_fields(house: House, grids: HouseGrids) -> GeodesicFields:
    """Solve the distance field of every present goal category (FMM kernel)."""
    cats, success = success_regions(house, grids)
    if cats.size == 0:
        return GeodesicFields(cats, np.zeros((0, *grids.navigable.shape), np.float32), success)
    free = np.broadcast_to(grids.navigable, success.shape)
    # A first budget that covers most houses: twice the grid's perimeter half.
    budget = 2 * sum(grids.navigable.shape)
    dist, _ = fmm_distance_adaptive(free, success, grids.transform.cell_size_m, num_iters=budget)
    return GeodesicFields(cats, dist.astype(np.float32), success)
