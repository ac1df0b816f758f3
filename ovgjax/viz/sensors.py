"""What the simulated agent sees, as pictures: one row per step (RGB, depth, segmentation, panorama)."""

from __future__ import annotations

import cv2
import numpy as np

from ovgjax.config import ACTIONS
from ovgjax.sim import SimConfig

_ACTION_NAMES = {
    ACTIONS.stop: "stop",
    ACTIONS.move_forward: "forward",
    ACTIONS.turn_left: "left",
    ACTIONS.turn_right: "right",
}


def _colour_ids(ids: np.ndarray) -> np.ndarray:
    """uint8[H, W, 3] a stable colour per id (black for -1)."""
    ids = ids.astype(np.int64)
    rgb = np.stack([(ids * 67 + 40) % 255, (ids * 151 + 90) % 255, (ids * 29 + 160) % 255], -1)
    return np.where((ids < 0)[..., None], 0, rgb).astype(np.uint8)


def _depth_image(depth: np.ndarray, max_m: float) -> np.ndarray:
    grey = (255 * np.clip(depth / max_m, 0, 1)).astype(np.uint8)
    return cv2.applyColorMap(grey, cv2.COLORMAP_VIRIDIS)


def episode_strip(obs_list, actions, cfg: SimConfig, scale: int = 2) -> np.ndarray:
    """uint8 BGR image: one row per step (RGB | depth | segmentation | panorama)."""
    rows = []
    for obs, action in zip(obs_list, actions):
        f = obs.front
        rgb = np.asarray(f.rgb)[..., ::-1]
        depth = _depth_image(np.asarray(f.depth), cfg.camera.max_depth_m)
        seg = _colour_ids(np.asarray(f.semantic))[..., ::-1]
        front = np.concatenate([rgb, depth, seg], 1)
        front = cv2.resize(front, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        pano = np.concatenate(list(np.asarray(obs.panorama.rgb)), 1)[..., ::-1]
        pano = cv2.resize(
            pano, (pano.shape[1] * front.shape[0] // pano.shape[0], front.shape[0]), interpolation=cv2.INTER_NEAREST
        )
        row = np.concatenate([front, np.full((front.shape[0], 6, 3), 255, np.uint8), pano], 1)
        x, y, h = np.asarray(obs.pose)
        label = f"({x:.2f}, {y:.2f}) {np.degrees(h):.0f} deg -> {_ACTION_NAMES[int(action)]}"
        cv2.putText(row, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(row, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(row)
    header = np.full((24, rows[0].shape[1], 3), 255, np.uint8)
    cv2.putText(
        header,
        "front RGB | depth | segmentation | panorama views 0-11 (heading + 30 deg * k)",
        (6, 17),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.5,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    return np.concatenate([header, *rows], 0)
