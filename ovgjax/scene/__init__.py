"""Procedural houses, their rasters, oracle geodesics and ObjectNav episodes.

Host-side (numpy, OpenCV); the oracle fields use ``ovgjax.kernels``.
"""

from ovgjax.scene.arrays import (
    DEFAULT_MAX_BOXES,
    HouseGrids,
    SceneArrays,
    rasterise,
    room_type_ids,
    scene_arrays,
)
from ovgjax.scene.episodes import (
    PRESETS,
    Episode,
    PreparedHouse,
    Preset,
    distance_bin,
    generate_split,
    house_seeds,
    interleave,
    prepare_house,
    prepare_houses,
    sample_episodes,
    stratify,
    under_success_rule,
)
from ovgjax.scene.geodesic import GeodesicFields, geodesic_fields, success_regions
from ovgjax.scene.habitat import check_in_houses, episodes_to_json, load_episodes, save_episodes
from ovgjax.scene.house import Box, Door, House, HouseConfig, Room, generate_house
from ovgjax.scene.raster import GridTransform
from ovgjax.scene.vocab import ROOM_TYPES, vocab

__all__ = [
    "DEFAULT_MAX_BOXES",
    "PRESETS",
    "ROOM_TYPES",
    "Box",
    "Door",
    "Episode",
    "GeodesicFields",
    "GridTransform",
    "House",
    "HouseConfig",
    "HouseGrids",
    "PreparedHouse",
    "Preset",
    "Room",
    "SceneArrays",
    "check_in_houses",
    "distance_bin",
    "episodes_to_json",
    "generate_house",
    "generate_split",
    "geodesic_fields",
    "house_seeds",
    "interleave",
    "load_episodes",
    "prepare_house",
    "prepare_houses",
    "rasterise",
    "room_type_ids",
    "sample_episodes",
    "save_episodes",
    "scene_arrays",
    "stratify",
    "success_regions",
    "under_success_rule",
    "vocab",
]
