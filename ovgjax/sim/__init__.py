"""The MJX simulator: batched physics, ray-cast RGB-D and panorama, noise."""

from ovgjax.sim.env import (
    EnvScene,
    Observation,
    Sim,
    SimConfig,
    SimParams,
    SimState,
    StepInfo,
    load_scene,
    load_scenes,
    make_sim,
    sim_config,
    start_poses,
)
from ovgjax.sim.render import (
    FLOPS_PER_RAY_BOX,
    CameraSpec,
    RenderScene,
    View,
    camera_rays,
    cast_rays,
    panorama_headings,
    panorama_view_spec,
    render_panorama,
    render_scene,
    render_view,
)
from ovgjax.sim.world import PhysicsBoxes, PhysicsConfig, make_template, physics_boxes

__all__ = [
    "FLOPS_PER_RAY_BOX", "CameraSpec", "EnvScene", "Observation", "PhysicsBoxes",
    "PhysicsConfig", "RenderScene", "Sim", "SimConfig", "SimParams", "SimState", "StepInfo",
    "View", "camera_rays", "cast_rays", "load_scene", "load_scenes", "make_sim", "make_template",
    "panorama_headings", "panorama_view_spec", "physics_boxes", "render_panorama",
    "render_scene", "render_view", "sim_config", "start_poses",
]
