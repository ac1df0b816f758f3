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
    episodes_to_json,
    generate_split,
    house_seeds,
    load_episodes,
    prepare_house,
    sample_episodes,
    save_episodes,
)
from ovgjax.scene.geodesic import GeodesicFields, geodesic_fields, success_regions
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
    "episodes_to_json",
    "generate_house",
    "generate_split",
    "geodesic_fields",
    "house_seeds",
    "load_episodes",
    "prepare_house",
    "rasterise",
    "room_type_ids",
    "sample_episodes",
    "save_episodes",
    "scene_arrays",
    "success_regions",
    "vocab",
]
