"""The padded Object Value Graph: construction from observations, jit + vmap.

The OVG pytree (``init``, ``add_node``, ``connect``, ``expand``,
``observe_visited``, ``observe_candidates``, ``visit``, ``panorama_links``),
the egocentric local map from front depth, and the feature-free ranking
rules every ranking number is compared with (``ranking``).
"""

from ovgjax.geometry import start_frame_to_world, world_to_start_frame
from ovgjax.ovg.graph import (
    OVG,
    OVGSpec,
    add_node,
    candidate_points,
    connect,
    expand,
    init,
    nearest_node,
    observe_candidates,
    observe_visited,
    panorama_links,
    placeholder_index,
    visit,
)
from ovgjax.ovg.local_map import LocalMap, LocalMapSpec, inflate, local_map, segment_clear

__all__ = [
    "OVG",
    "LocalMap",
    "LocalMapSpec",
    "OVGSpec",
    "add_node",
    "candidate_points",
    "connect",
    "expand",
    "inflate",
    "init",
    "local_map",
    "nearest_node",
    "observe_candidates",
    "observe_visited",
    "panorama_links",
    "placeholder_index",
    "segment_clear",
    "start_frame_to_world",
    "visit",
    "world_to_start_frame",
]
