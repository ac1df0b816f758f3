"""Fixed-size arrays of one house, ready for batching, and its rasterised grids."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ovgjax.config import AGENT, GRID
from ovgjax.scene import raster
from ovgjax.scene.house import House, blocks_agent
from ovgjax.scene.vocab import ROOM_TYPES, vocab

DEFAULT_MAX_BOXES = 512


class SceneArrays(NamedTuple):
    """One house as padded box arrays (stack them for a batch).

    Attributes:
      centre: float32[B, 3] box centres (x, y, z), metres.
      half: float32[B, 3] half-sizes along the box's own axes, metres.
      yaw: float32[B] rotation about +z, radians.
      class_id: int32[B] semantic class (``ovgjax.scene.vocab``); -1 padding.
      material_id: int32[B] material; -1 padding.
      instance_id: int32[B] instance (unique within the house); 0 padding.
      valid: bool[B] False for padding.
      room_type: int32[B] type (``ROOM_TYPES``) of the room the box belongs to
        (walls and floors: the room they bound); -1 padding, boxes of no
        room and rooms of a type ``ROOM_TYPES`` does not name.
    """

    centre: np.ndarray
    half: np.ndarray
    yaw: np.ndarray
    class_id: np.ndarray
    material_id: np.ndarray
    instance_id: np.ndarray
    valid: np.ndarray
    room_type: np.ndarray


def scene_arrays(house: House, max_boxes: int = DEFAULT_MAX_BOXES) -> SceneArrays:
    """Pack ``house.boxes`` into arrays padded to ``max_boxes``.

    Padding boxes sit far below the floor with zero size, so nothing sees or
    touches them.

    Raises:
      ValueError: the house has more boxes than ``max_boxes`` (never truncated).
    """
    n = len(house.boxes)
    if n > max_boxes:
        raise ValueError(
            f"house {house.seed} has {n} boxes, more than max_boxes={max_boxes}; "
            "raise max_boxes (or generate smaller houses)"
        )
    centre = np.zeros((max_boxes, 3), np.float32)
    centre[:, 2] = -1000.0
    half = np.zeros((max_boxes, 3), np.float32)
    yaw = np.zeros(max_boxes, np.float32)
    cls = np.full(max_boxes, -1, np.int32)
    mat = np.full(max_boxes, -1, np.int32)
    inst = np.zeros(max_boxes, np.int32)
    valid = np.zeros(max_boxes, bool)
    room = np.full(max_boxes, -1, np.int32)
    types = [ROOM_TYPES.index(r.room_type) if r.room_type in ROOM_TYPES else -1 for r in house.rooms]
    for i, b in enumerate(house.boxes):
        centre[i], half[i], yaw[i] = b.centre, b.half, b.yaw
        cls[i], mat[i], inst[i], valid[i] = b.class_id, b.material_id, b.instance_id, True
        room[i] = types[b.room] if 0 <= b.room < len(types) else -1
    return SceneArrays(centre, half, yaw, cls, mat, inst, valid, room)


class HouseGrids(NamedTuple):
    """Top-down rasters of a house at ``transform.cell_size_m``.

    Attributes:
      transform: world <-> grid transform.
      navigable: bool[H, W] cells where the agent's centre may be (inside a
        room, farther than the agent radius from any obstacle it could touch).
      obstacle: bool[H, W] cells covered by a wall or an object below the
        agent's height (before inflation).
      semantic: int32[H, W] class of the top-most box over each cell; -1
        outside the house.
      instance: int32[H, W] instance of that box; 0 outside.
      room: int32[H, W] room index; -1 outside.
    """

    transform: raster.GridTransform
    navigable: np.ndarray
    obstacle: np.ndarray
    semantic: np.ndarray
    instance: np.ndarray
    room: np.ndarray


def rasterise(
    house: House, cell_size_m: float = GRID.cell_size_m, margin_m: float = 0.25, pad_to: int = 32
) -> HouseGrids:
    """Rasterise ``house`` into navigable / obstacle / semantic / instance grids.

    The grid covers the house plus ``margin_m`` on every side; its sides are
    rounded up to a multiple of ``pad_to`` cells so that houses of similar
    size share compiled kernels.
    """
    w, d = house.size_m
    rows = int(math.ceil((d + 2 * margin_m) / cell_size_m / pad_to)) * pad_to
    cols = int(math.ceil((w + 2 * margin_m) / cell_size_m / pad_to)) * pad_to
    t = raster.GridTransform((-margin_m, -margin_m), cell_size_m, (rows, cols))
    v = vocab()
    inside = np.zeros(t.shape, np.uint8)
    room = np.full(t.shape, -1, np.int32)
    for r, rm in enumerate(house.rooms):
        x0, y0, x1, y1 = rm.rect
        c, h = ((x0 + x1) / 2, (y0 + y1) / 2), ((x1 - x0) / 2, (y1 - y0) / 2)
        raster.fill_box(inside, t, c, h, 0.0)
        raster.fill_box(room, t, c, h, 0.0, value=r)
    obstacle = np.zeros(t.shape, np.uint8)
    semantic = np.full(t.shape, -1, np.int32)
    instance = np.zeros(t.shape, np.int32)
    # Paint from the lowest top surface up so each cell keeps the top-most box.
    for b in sorted(house.boxes, key=lambda b: b.centre[2] + b.half[2]):
        if b.class_id == v.ceiling_id:
            continue  # the top-down map shows what lies under the ceiling
        raster.fill_box(semantic, t, b.centre[:2], b.half[:2], b.yaw, value=b.class_id)
        raster.fill_box(instance, t, b.centre[:2], b.half[:2], b.yaw, value=b.instance_id)
        bottom, top = b.centre[2] - b.half[2], b.centre[2] + b.half[2]
        if b.class_id != v.floor_id and blocks_agent(bottom, top):
            raster.fill_box(obstacle, t, b.centre[:2], b.half[:2], b.yaw)
    free = inside.astype(bool) & ~obstacle.astype(bool)
    navigable = raster.inflate_free(free, AGENT.radius_m, cell_size_m) & inside.astype(bool)
    return HouseGrids(t, navigable, obstacle.astype(bool), semantic, instance, room)


def room_type_ids(house: House) -> np.ndarray:
    """int32[R] room type id (``ROOM_TYPES``) of each room."""
    return np.array([ROOM_TYPES.index(r.room_type) for r in house.rooms], np.int32)


def boxes_to_arrays(boxes: list[tuple], max_boxes: int) -> SceneArrays:
    """SceneArrays from explicit boxes (constructed scenes for tests and demos).

    Args:
      boxes: (centre (3,), half (3,), yaw, class_id, material_id, instance_id)
        tuples; max_boxes: padding size.
    """
    from ovgjax.scene.house import Box, House

    house = House(
        seed=0,
        size_m=(0.0, 0.0),
        rooms=[],
        doors=[],
        boxes=[Box(tuple(c), tuple(h), float(y), int(k), int(m), int(i), 0) for c, h, y, k, m, i in boxes],
    )
    return scene_arrays(house, max_boxes)
