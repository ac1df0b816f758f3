"""Jitted, fixed-iteration planning kernels (vmappable over batches).

- :func:`fmm_distance`: geodesic distance on an occupancy grid (first-order
  Eikonal, the solution of first-order fast marching).
- :func:`fmm_action`: the next discrete action from a distance field;
  :func:`action_cells`: the cells it reads (an FMM ``watch``).
- :func:`dijkstra`, :func:`shortest_path`, :func:`first_hop`: shortest paths
  on a padded dense graph.
"""

from ovgjax.kernels.dijkstra import dijkstra, first_hop, shortest_path
from ovgjax.kernels.fmm import (
    fmm_distance,
    fmm_distance_adaptive,
    godunov_update,
    hop_budget,
)
from ovgjax.kernels.planner import PlannerStep, action_cells, fmm_action, wrap_angle

__all__ = [
    "PlannerStep",
    "action_cells",
    "dijkstra",
    "first_hop",
    "fmm_action",
    "fmm_distance",
    "fmm_distance_adaptive",
    "godunov_update",
    "hop_budget",
    "shortest_path",
    "wrap_angle",
]
