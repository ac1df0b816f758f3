"""Top-down pictures of houses (OpenCV, host side)."""

from __future__ import annotations

import cv2
import numpy as np

from ovgjax.config import GOAL_CATEGORIES
from ovgjax.scene.arrays import HouseGrids
from ovgjax.scene.house import House
from ovgjax.scene.raster import box_corners
from ovgjax.scene.vocab import ROOM_TYPES, vocab

# One colour (BGR) per room type, light enough for labels on top.
ROOM_COLOURS: dict[str, tuple[int, int, int]] = {
    "bedroom": (214, 190, 250),
    "bathroom": (250, 220, 170),
    "kitchen": (170, 230, 250),
    "living_room": (180, 240, 190),
    "dining_room": (160, 200, 240),
    "office": (230, 230, 200),
    "hallway": (215, 215, 215),
    "laundry_room": (240, 200, 220),
    "rec_room": (190, 250, 240),
    "garage": (175, 175, 190),
}
_GOAL_COLOUR = (40, 40, 200)
_DISTRACTOR_COLOUR = (110, 110, 110)


def draw_house(house: House, grids: HouseGrids, px_per_m: float = 60.0, labels: bool = True) -> np.ndarray:
    """uint8[H, W, 3] BGR top-down map: rooms by type, walls, doors, objects.

    Non-navigable floor is hatched darker; goal-category objects are outlined
    red, distractors grey; wall-mounted objects are drawn as thin bars.
    """
    v = vocab()
    w_m, d_m = house.size_m
    margin = 0.6
    scale = px_per_m
    legend_w = 170
    width = int((w_m + 2 * margin) * scale) + legend_w
    height = int((d_m + 2 * margin) * scale)
    img = np.full((height, width, 3), 255, np.uint8)

    def px(xy):  # world (x, y) -> image (u, v), y up
        xy = np.asarray(xy, float)
        return np.stack([(xy[..., 0] + margin) * scale, height - (xy[..., 1] + margin) * scale], -1)

    for room in house.rooms:
        x0, y0, x1, y1 = room.rect
        pts = px(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])).astype(np.int32)
        cv2.fillPoly(img, [pts], ROOM_COLOURS[room.room_type])
    # Shade cells where the agent's centre cannot go.
    t = grids.transform
    rows, cols = np.nonzero(~grids.navigable & (grids.room >= 0))
    if rows.size:
        centres = px(t.cell_to_world(np.stack([rows, cols], -1))).astype(np.int32)
        overlay = img.copy()
        for u, vv in centres[::1]:
            overlay[max(vv, 0) : vv + 1, max(u, 0) : u + 1] = (0, 0, 0)
        img = cv2.addWeighted(overlay, 0.12, img, 0.88, 0)
    order = sorted(house.boxes, key=lambda b: b.centre[2] + b.half[2])
    for b in order:
        if b.class_id in (v.floor_id, v.ceiling_id):
            continue
        pts = px(box_corners(b.centre[:2], b.half[:2], b.yaw)).astype(np.int32)
        if b.class_id == v.wall_id:
            cv2.fillPoly(img, [pts], (30, 30, 30))
            continue
        is_goal = b.class_id < len(GOAL_CATEGORIES)
        fill = tuple(int(c) for c in v.material_rgb[b.material_id][::-1])
        cv2.fillPoly(img, [pts], fill)
        cv2.polylines(
            img, [pts], True, _GOAL_COLOUR if is_goal else _DISTRACTOR_COLOUR, 2 if is_goal else 1, cv2.LINE_AA
        )
    for d in house.doors:
        a, b_ = d.span
        seg = [[a, d.at], [b_, d.at]] if d.axis == 0 else [[d.at, a], [d.at, b_]]
        p = px(np.array(seg)).astype(np.int32)
        cv2.line(img, tuple(p[0]), tuple(p[1]), (40, 120, 200), 3, cv2.LINE_AA)
    if labels:
        for b in house.objects():
            name = v.classes[b.class_id].replace("_", " ")
            u, vv = px(b.centre[:2]).astype(int)
            cv2.putText(
                img, name, (u - 3 * len(name), vv + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 3, cv2.LINE_AA
            )
            cv2.putText(
                img,
                name,
                (u - 3 * len(name), vv + 4),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.35,
                (0, 0, 0) if b.class_id < len(GOAL_CATEGORIES) else (90, 90, 90),
                1,
                cv2.LINE_AA,
            )
    # Legend.
    x = width - legend_w + 10
    cv2.putText(img, f"house {house.seed}", (x, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"{w_m:.1f} x {d_m:.1f} m", (x, 40), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for i, name in enumerate(ROOM_TYPES):
        y = 62 + 20 * i
        cv2.rectangle(img, (x, y - 11), (x + 14, y + 3), ROOM_COLOURS[name], -1)
        cv2.putText(img, name.replace("_", " "), (x + 20, y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    y = 62 + 20 * len(ROOM_TYPES) + 10
    cv2.line(img, (x, y - 4), (x + 14, y - 4), (40, 120, 200), 3)
    cv2.putText(img, "door", (x + 20, y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.rectangle(img, (x, y + 10), (x + 14, y + 22), _GOAL_COLOUR, 2)
    cv2.putText(img, "goal category", (x + 20, y + 21), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "shaded: not navigable", (x, y + 44), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    return img
