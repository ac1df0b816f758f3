"""rerun-sdk recordings (``.rrd`` files, open with ``rerun FILE``)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import rerun as rr

from ovgjax.config import GOAL_CATEGORIES
from ovgjax.scene.house import House
from ovgjax.scene.vocab import vocab


def new_recording(name: str) -> rr.RecordingStream:
    """A recording stream that is not spawned or connected (save it to a file)."""
    return rr.RecordingStream(f"ovgjax_{name}")


def log_house(
    rec: rr.RecordingStream, house: House, topdown_bgr: np.ndarray | None = None, path: str = "house"
) -> None:
    """Log the house's boxes in 3-D (coloured by material, labelled) and its map."""
    v = vocab()
    boxes = [b for b in house.boxes if b.class_id not in (v.floor_id, v.ceiling_id)]
    centres = np.array([b.centre for b in boxes], np.float32)
    halves = np.array([b.half for b in boxes], np.float32)
    yaw = np.array([b.yaw for b in boxes], np.float32)
    quats = np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], -1)
    colours = v.material_rgb[[b.material_id for b in boxes]]
    labels = [v.classes[b.class_id] if b.class_id < len(GOAL_CATEGORIES) else "" for b in boxes]
    rec.log(
        f"{path}/boxes",
        rr.Boxes3D(
            centers=centres, half_sizes=halves, quaternions=quats, colors=colours, labels=labels, fill_mode="solid"
        ),
        static=True,
    )
    floors = [b for b in house.boxes if b.class_id == v.floor_id]
    rec.log(
        f"{path}/floors",
        rr.Boxes3D(
            centers=[b.centre for b in floors],
            half_sizes=[b.half for b in floors],
            colors=v.material_rgb[[b.material_id for b in floors]],
            labels=[house.rooms[b.room].room_type for b in floors],
            fill_mode="solid",
        ),
        static=True,
    )
    if topdown_bgr is not None:
        rec.log(f"{path}/topdown", rr.Image(cv2.cvtColor(topdown_bgr, cv2.COLOR_BGR2RGB)), static=True)


def save(rec: rr.RecordingStream, path: str | Path) -> Path:
    """Write the recording to ``path`` (.rrd)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec.save(str(path))
    return path
