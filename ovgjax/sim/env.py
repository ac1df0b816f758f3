"""The batched simulator: reset, step (physics), observe (ray-cast sensors).

    sim = make_sim(SimConfig())
    scenes = load_scenes([scene_arrays(h) for h in houses], sim.config)  # stacked
    state = jax.vmap(sim.reset)(scenes, start_poses, params)
    state, info = jax.jit(jax.vmap(sim.step))(state, actions, keys)
    obs = jax.jit(jax.vmap(sim.observe))(state, keys)

A discrete action becomes a target pose (commanded motion plus actuation
noise); ``substeps`` physics steps drive the base toward it with
force-limited velocity control (the commanded velocity covers the remaining
error in the remaining sub-steps, capped at the base's top speed), contacts
stop or slide it, and the base brakes to rest at the end of the action.
Everything is a pure function of arrays; static settings are closed over.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.geometry import rotate
from ovgjax.kernels import wrap_angle
from ovgjax.scene.arrays import DEFAULT_MAX_BOXES, SceneArrays
from ovgjax.sim import noise as noise_lib
from ovgjax.sim._mjx import mjx
from ovgjax.sim.render import (
    CameraSpec,
    RenderScene,
    View,
    panorama_offsets,
    panorama_view_spec,
    render_panorama,
    render_scene,
    render_view,
)
from ovgjax.sim.world import (
    PhysicsBoxes,
    PhysicsConfig,
    contact_active,
    house_model,
    make_template,
    nearest_pieces,
    physics_boxes,
    to_device,
)

RENDERERS = ("jax", "warp")


@dataclass(frozen=True)
class SimConfig:
    """Static simulator settings.

    Attributes:
      physics: physics model and sub-stepping; camera: the front RGB-D camera;
      panorama_view: one of the 12 panorama views; render_chunk: boxes per
      ray-casting scan step; render_candidates: boxes each image column
      tests (``ovgjax.sim.render.cast_view``), 0 to test every box (the
      brute-force reference, same images); max_boxes: padding of the scene
      arrays; renderer: "jax" (ovgjax's ray caster, every backend) or
      "warp" (MJX-Warp's BVH ray caster for the hits, ovgjax's shading;
      NVIDIA GPUs, the ``warp`` extra; ``ovgjax.sim.warp_render``).
    """

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    camera: CameraSpec = field(default_factory=CameraSpec)
    panorama_view: CameraSpec = field(default_factory=panorama_view_spec)
    render_chunk: int = 64
    render_candidates: int = 16
    max_boxes: int = DEFAULT_MAX_BOXES
    renderer: str = "jax"

    def __post_init__(self):
        if self.renderer not in RENDERERS:
            raise ValueError(f"renderer must be one of {', '.join(RENDERERS)}, got {self.renderer!r}")


class SimParams(NamedTuple):
    """Traced settings (vmappable): noise multipliers, float32[] each (0 = off)."""

    actuation_noise: jax.Array
    depth_noise: jax.Array

    @staticmethod
    def clean() -> SimParams:
        return SimParams(jnp.float32(0.0), jnp.float32(0.0))

    @staticmethod
    def noisy(multiplier: float = 1.0) -> SimParams:
        return SimParams(jnp.float32(multiplier), jnp.float32(multiplier))


class EnvScene(NamedTuple):
    """One house on the device: what the renderer and the physics need."""

    render: RenderScene
    physics: PhysicsBoxes


class SimState(NamedTuple):
    """State of one environment.

    Attributes:
      scene: the house; data: MJX data (qpos = x m, y m, yaw rad unwrapped);
      pose: float32[3] ground-truth (x, y, heading wrapped to [-pi, pi));
      collided: bool[] the last action touched an obstacle; travelled_m:
      float32[] path length so far; steps: int32[] actions taken; params:
      the noise multipliers.
    """

    scene: EnvScene
    data: mjx.Data
    pose: jax.Array
    collided: jax.Array
    travelled_m: jax.Array
    steps: jax.Array
    params: SimParams


class StepInfo(NamedTuple):
    """What one step reports: the target pose float32[3] it aimed at and the
    displacement float32[] it achieved (m)."""

    target: jax.Array
    moved_m: jax.Array


class Observation(NamedTuple):
    """Sensor readings of one environment.

    Attributes:
      front: View of the front RGB-D camera (depth noisy if enabled).
      panorama: View with a leading axis of 12; view k looks at the agent's
        heading + 30 deg * k.
      pose: float32[3] ground-truth pose (for the clean setting and oracles).
    """

    front: View
    panorama: View
    pose: jax.Array


class Sim(NamedTuple):
    """The simulator's pure functions, closed over a static ``SimConfig``."""

    config: SimConfig
    template: mjx.Model
    reset: Callable[[EnvScene, jax.Array, SimParams], SimState]  # (scene, start pose [3], params)
    step: Callable[[SimState, jax.Array, jax.Array], tuple[SimState, StepInfo]]  # (state, action, key)
    observe: Callable[[SimState, jax.Array], Observation]  # (state, key): front view, panorama, pose
    observe_front: Callable[[SimState, jax.Array], View]  # the front view alone
    observe_panorama: Callable[[SimState, jax.Array], View]  # the panorama alone
    # The same three on a batch of environments (states and keys with a leading
    # axis): a vmap of the above, or one batched call of the Warp renderer.
    observe_batch: Callable[[SimState, jax.Array], Observation]
    observe_front_batch: Callable[[SimState, jax.Array], View]
    observe_panorama_batch: Callable[[SimState, jax.Array], View]


def load_scene(scene: SceneArrays, cfg: SimConfig) -> EnvScene:
    """Host side: one house's scene arrays as an EnvScene on the device."""
    if scene.centre.shape[0] != cfg.max_boxes:
        raise ValueError(
            f"scene arrays hold {scene.centre.shape[0]} boxes, the simulator expects max_boxes={cfg.max_boxes}"
        )
    phys = physics_boxes(scene, cfg.physics)
    return EnvScene(render_scene(scene), to_device(phys))


def load_scenes(scenes: list[SceneArrays], cfg: SimConfig) -> EnvScene:
    """A batch of houses, stacked along a leading axis."""
    loaded = [load_scene(s, cfg) for s in scenes]
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *loaded)


def _noisy_depth(key, depth, multiplier, spec: CameraSpec):
    """Redwood noise on float32[..., H, W], then the camera's range again; 0
    (no reading) stays 0."""
    noisy = noise_lib.redwood_depth(key, depth, multiplier)
    return jnp.where(noisy > 0, jnp.clip(noisy, spec.min_depth_m, spec.max_depth_m), 0.0)


def observe_keys(key: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The (front, panorama) noise keys that ``Sim.observe`` draws from ``key``."""
    k_front, k_pano = jax.random.split(key)
    return k_front, k_pano


def make_sim(cfg: SimConfig | None = None) -> Sim:
    """Build the simulator for ``cfg`` (compile-time constants closed over)."""
    cfg = cfg or SimConfig()
    _, template = make_template(cfg.physics)
    phys = cfg.physics
    n_sub = phys.substeps
    dt = phys.timestep_s

    def reset(scene: EnvScene, start_pose: jax.Array, params: SimParams) -> SimState:
        """State at ``start_pose`` float32[3] (x m, y m, heading rad)."""
        start_pose = jnp.asarray(start_pose, jnp.float32)
        data = mjx.make_data(template)
        data = data.replace(qpos=start_pose, qvel=jnp.zeros(3, jnp.float32))
        return SimState(
            scene,
            data,
            start_pose.at[2].set(wrap_angle(start_pose[2])),
            jnp.array(False),
            jnp.float32(0.0),
            jnp.int32(0),
            params,
        )

    def step(state: SimState, action: jax.Array, key: jax.Array) -> tuple[SimState, StepInfo]:
        """Apply one discrete action (int32[] id) with physics sub-steps."""
        action = jnp.asarray(action, jnp.int32)
        d_body, d_yaw = noise_lib.actuation_noise(key, action, state.params.actuation_noise)
        command = noise_lib.commanded_motion(action)
        fwd, turn = command[0], command[2]
        q0 = state.data.qpos
        body = jnp.stack([fwd + d_body[0], d_body[1]])
        target = jnp.concatenate([q0[:2] + rotate(body, q0[2]), (q0[2] + turn + d_yaw)[None]])
        pieces = state.scene.physics
        if phys.contact_boxes and phys.contact_boxes < pieces.pos.shape[0]:
            pieces = nearest_pieces(pieces, q0[:2], phys.contact_boxes)
        model = house_model(template, pieces)

        def sub(carry, i):
            data, touched = carry
            remaining = jnp.maximum(n_sub - i, 1).astype(jnp.float32)
            vel = (target - data.qpos) / (dt * remaining)
            speed = jnp.linalg.norm(vel[:2])
            vel = jnp.concatenate(
                [
                    vel[:2] * jnp.minimum(1.0, phys.max_speed_mps / jnp.maximum(speed, 1e-9)),
                    jnp.clip(vel[2:], -phys.max_turn_rps, phys.max_turn_rps),
                ]
            )
            data = mjx.step(model, data.replace(ctrl=vel))
            return (data, touched | contact_active(data)), None

        (data, touched), _ = jax.lax.scan(sub, (state.data, jnp.array(False)), jnp.arange(n_sub))
        data = data.replace(qvel=jnp.zeros_like(data.qvel))  # the base brakes to rest
        moved = jnp.linalg.norm(data.qpos[:2] - q0[:2])
        pose = jnp.stack([data.qpos[0], data.qpos[1], wrap_angle(data.qpos[2])])
        new = state._replace(
            data=data, pose=pose, collided=touched, travelled_m=state.travelled_m + moved, steps=state.steps + 1
        )
        return new, StepInfo(target, moved)

    def front_noise(state: SimState, key: jax.Array, front: View) -> View:
        return front._replace(depth=_noisy_depth(key, front.depth, state.params.depth_noise, cfg.camera))

    def panorama_noise(state: SimState, key: jax.Array, pano: View) -> View:
        # The views' noise in one draw (``noise_lib.redwood_depth``).
        return pano._replace(depth=_noisy_depth(key, pano.depth, state.params.depth_noise, cfg.panorama_view))

    def observe_front(state: SimState, key: jax.Array) -> View:
        """Render the front RGB-D camera (depth noise from ``key``)."""
        front = render_view(state.scene.render, state.pose, cfg.camera, cfg.render_chunk, cfg.render_candidates)
        return front_noise(state, key, front)

    def observe_panorama(state: SimState, key: jax.Array) -> View:
        """Render the 12-view panorama (depth noise from ``key``)."""
        scene, view = state.scene.render, cfg.panorama_view
        pano = render_panorama(scene, state.pose[:2], state.pose[2], view, cfg.render_chunk, cfg.render_candidates)
        return panorama_noise(state, key, pano)

    def observe(state: SimState, key: jax.Array) -> Observation:
        """Render the front camera and the panorama at the current pose
        (``observe_front`` and ``observe_panorama`` with ``observe_keys(key)``)."""
        k_front, k_pano = observe_keys(key)
        return Observation(observe_front(state, k_front), observe_panorama(state, k_pano), state.pose)

    if cfg.renderer == "warp":
        front_batch, panorama_batch = _warp_observers(cfg, front_noise, panorama_noise)
    else:
        front_batch, panorama_batch = jax.vmap(observe_front), jax.vmap(observe_panorama)

    def observe_batch(states: SimState, keys: jax.Array) -> Observation:
        k_front, k_pano = jax.vmap(observe_keys)(keys)
        return Observation(front_batch(states, k_front), panorama_batch(states, k_pano), states.pose)

    return Sim(
        cfg, template, reset, step, observe, observe_front, observe_panorama, observe_batch, front_batch, panorama_batch
    )


def _warp_observers(cfg: SimConfig, front_noise, panorama_noise):
    """Batched (front, panorama) observers on MJX-Warp's renderer. Its render
    context fixes the number of worlds, so one is made per batch size that
    comes (a static shape under ``jit``), on first use, and kept."""
    from ovgjax.sim.warp_render import make_warp_views

    offsets = panorama_offsets()  # as the JAX path aims them
    made: dict = {}

    def renderer(kind: str, n: int):
        if (kind, n) not in made:
            with jax.ensure_compile_time_eval():
                if kind == "front":
                    made[kind, n] = make_warp_views(cfg.max_boxes, cfg.camera, n)
                else:
                    made[kind, n] = make_warp_views(cfg.max_boxes, cfg.panorama_view, n, offsets)
        return made[kind, n]

    def front_batch(states: SimState, keys: jax.Array) -> View:
        views = renderer("front", keys.shape[0])(states.scene.render, states.pose)
        return jax.vmap(front_noise)(states, keys, jax.tree_util.tree_map(lambda x: x[:, 0], views))

    def panorama_batch(states: SimState, keys: jax.Array) -> View:
        views = renderer("panorama", keys.shape[0])(states.scene.render, states.pose)
        return jax.vmap(panorama_noise)(states, keys, views)

    return front_batch, panorama_batch


def start_poses(episodes) -> np.ndarray:
    """float32[N, 3] (x, y, heading) start poses of ``ovgjax.scene.Episode``s."""
    return np.array([[*e.start_xy, e.start_heading_rad] for e in episodes], np.float32)


def sim_config(small: bool, renderer: str = "jax") -> SimConfig:
    """The simulator of collection and evaluation; ``small`` shrinks the
    cameras to 64x48 front and 16x24 panorama views (CPU runs); ``renderer``
    picks the ray caster (``SimConfig.renderer``)."""
    if not small:
        return SimConfig(renderer=renderer)
    return SimConfig(
        camera=CameraSpec(width=64, height=48),
        panorama_view=CameraSpec(width=16, height=24, hfov_deg=30.0),
        renderer=renderer,
    )
