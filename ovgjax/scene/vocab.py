"""The scene vocabulary: room types, semantic classes and materials.

Semantic class ids: the 21 goal categories first (their Habitat ids 0-20),
then the distractor objects of ``data/house_priors.json`` in file order, then
the structural classes ``wall`` and ``floor``. Material ids follow
``data/materials.json``. Room type ids follow ``ROOM_TYPES``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ovgjax.config import GOAL_CATEGORIES
from ovgjax.data import load_table

ROOM_TYPES: tuple[str, ...] = (
    "bedroom",
    "bathroom",
    "kitchen",
    "living_room",
    "dining_room",
    "office",
    "hallway",
    "laundry_room",
    "rec_room",
    "garage",
)
STRUCTURAL: tuple[str, ...] = ("wall", "floor", "ceiling")


@dataclass(frozen=True)
class ObjectSpec:
    """One object class of the catalogue.

    Attributes:
      name: class name; class_id: semantic id.
      size_m: nominal (width along the wall, depth, height) in metres.
      placement: ``wall`` (back against a wall), ``free`` (anywhere in the
        room), ``wall_mounted`` (on a wall at ``mount_height_m``, above the
        agent), ``on_top`` (on one of ``supports``, else on the floor).
      material: default material name.
    """

    name: str
    class_id: int
    size_m: tuple[float, float, float]
    placement: str
    material: str
    mount_height_m: float = 0.0
    supports: tuple[str, ...] = ()


@dataclass(frozen=True)
class Vocab:
    """Every name ovgjax's scenes use, with its id."""

    classes: tuple[str, ...]
    objects: dict[str, ObjectSpec]
    materials: tuple[str, ...]
    material_rgb: np.ndarray  # uint8[M, 3]
    material_pattern: tuple[str, ...]
    material_scale_m: np.ndarray  # float32[M]

    def class_id(self, name: str) -> int:
        return self.classes.index(name)

    def material_id(self, name: str) -> int:
        return self.materials.index(name)

    @property
    def wall_id(self) -> int:
        return self.class_id("wall")

    @property
    def floor_id(self) -> int:
        return self.class_id("floor")

    @property
    def ceiling_id(self) -> int:
        return self.class_id("ceiling")


_PLACEMENTS = {"wall", "free", "wall_mounted", "on_top"}


@lru_cache(maxsize=None)
def vocab() -> Vocab:
    """The vocabulary built from ``data/house_priors.json`` and ``materials.json``."""
    priors = load_table("house_priors.json")
    mats = load_table("materials.json")["materials"]
    catalogue = priors["objects"]
    missing = [c for c in GOAL_CATEGORIES if c not in catalogue]
    if missing:
        raise ValueError(f"data/house_priors.json: goal categories {missing} have no entry")
    distractors = [n for n, o in catalogue.items() if o["kind"] == "distractor"]
    classes = (*GOAL_CATEGORIES, *distractors, *STRUCTURAL)
    materials = tuple(mats)
    objects = {}
    for name in (*GOAL_CATEGORIES, *distractors):
        o = catalogue[name]
        if o["placement"] not in _PLACEMENTS:
            raise ValueError(f"data/house_priors.json: {name} has placement {o['placement']!r}")
        if o["material"] not in mats:
            raise ValueError(f"data/house_priors.json: {name} uses unknown material {o['material']!r}")
        objects[name] = ObjectSpec(
            name=name,
            class_id=classes.index(name),
            size_m=tuple(float(s) for s in o["size_m"]),
            placement=o["placement"],
            material=o["material"],
            mount_height_m=float(o.get("mount_height_m", 0.0)),
            supports=tuple(o.get("supports", ())),
        )
    return Vocab(
        classes=classes,
        objects=objects,
        materials=materials,
        material_rgb=np.array([mats[m]["rgb"] for m in materials], np.uint8),
        material_pattern=tuple(mats[m]["pattern"] for m in materials),
        material_scale_m=np.array([mats[m]["scale_m"] for m in materials], np.float32),
    )
