"""The sensors' ray casting through MJX-Warp's batch renderer (optional: ``pip install 'ovgjax[warp]'``).

MuJoCo Warp ray-casts a BVH of each world's geoms on NVIDIA GPUs (and, slowly,
on Warp's CPU backend). Here every world is one house: a template model holds
``max_boxes`` box geoms and V cameras (one for the front view, twelve for the
panorama), the boxes' sizes are a per-world model field
(``mjx.put_model(..., batch_sizes={"geom_size": nworld})``) and their poses
and the cameras' are written straight into each world's data (static boxes
need no kinematics). Warp gives each pixel's depth and geom id, which is the
box slot; ``make_warp_views`` turns them into the ray's hit and lets
``render.view_from_hits`` shade it and look up its ids, as for the JAX
kernel's hits, so RGB has ovgjax's textures and every image is the JAX
kernel's up to float32 rounding (``SimConfig.renderer = "warp"`` runs it in
the rollout; ``ovgjax bench warp`` checks and times both on the same poses).

MuJoCo Warp's render context fixes the number of worlds and cannot be
vmapped: each maker returns a function of the whole batch.

Padding boxes are parked 10 m below the floor with 1 mm sides: a geom 1 km
away (where ``scene_arrays`` parks them for the JAX kernel) leaves MuJoCo
Warp's renderer seeing nothing at all.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from ovgjax.sim.render import (
    CameraSpec,
    RenderScene,
    View,
    _rotation_z,
    camera_frame,
    camera_rays,
    view_from_hits,
)

PARK_Z_M = -10.0
PARK_HALF_M = 1e-3
# Render contexts live as long as the process: a program dispatched with one
# runs after the Python call returns, and its FFI callback finds the context
# by key (a context collected meanwhile fails it with a KeyError).
_CONTEXTS: list = []
# The camera's (right, up, backward) axes as columns, at heading 0 (looking along +x).
_CAMERA_AT_HEADING_0 = jnp.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _template_xml(max_boxes: int, camera: CameraSpec, views: int) -> str:
    vfov = 2 * math.degrees(math.atan(math.tan(math.radians(camera.hfov_deg) / 2) * camera.height / camera.width))
    boxes = "".join(
        f'<geom name="box{i}" type="box" pos="0 0 {PARK_Z_M}" size="{PARK_HALF_M} {PARK_HALF_M} {PARK_HALF_M}"/>'
        for i in range(max_boxes)
    )
    cameras = "".join(
        f'<camera name="view{k}" pos="0 0 0" xyaxes="0 -1 0 0 0 1" fovy="{vfov}" '
        f'resolution="{camera.width} {camera.height}"/>'
        for k in range(views)
    )
    return f"<mujoco><worldbody>{boxes}{cameras}</worldbody></mujoco>"


def make_warp_cast(max_boxes: int, camera: CameraSpec, nworld: int, view_offsets_rad: tuple[float, ...] = (0.0,)):
    """``cast(scene, poses) -> (t float32[N, V, H*W], box int32[N, V, H*W])``:
    the nearest hit of every pixel of V cameras in each of ``nworld`` = N
    houses at once (jittable, not vmappable).

    Camera k of world i stands at ``poses[i]`` turned by
    ``view_offsets_rad[k]`` (one camera for the front view, twelve for the
    panorama); all V share one BVH per world.

    Args (of ``cast``):
      scene: RenderScene with a leading axis N (one house per world);
      poses: float32[N, 3] (x m, y m, heading rad), the cameras mounted at
        ``camera.mount_height_m``.

    ``t`` is the distance along each pixel's ray (+inf for none), ``box`` the
    slot of the box it meets (-1 for none), as ``render.cast_rays`` gives them.
    """
    import mujoco
    from mujoco import mjx

    views = len(view_offsets_rad)
    model = mujoco.MjModel.from_xml_string(_template_xml(max_boxes, camera, views))
    mx = mjx.put_model(model, impl="warp", batch_sizes={"geom_size": nworld})
    one = mjx.make_data(model, impl="warp")
    data = jax.jit(jax.vmap(lambda _: mjx.forward(mx, one)))(jnp.arange(nworld))  # per-world Data, as MJX batches it
    ctx = mjx.create_render_context(model, nworld, render_rgb=False, render_depth=True, render_seg=True)
    _CONTEXTS.append(ctx)
    offsets = jnp.asarray(view_offsets_rad, jnp.float32)
    # The cosine of each pixel's ray to the optical axis: depth / cos is the ray's length.
    cos = jnp.asarray(camera_rays(camera)[1])

    def cast(scene: RenderScene, poses: jax.Array) -> tuple[jax.Array, jax.Array]:
        valid = scene.valid[..., None]
        centre = jnp.where(valid, scene.centre, jnp.array([0.0, 0.0, PARK_Z_M]))
        half = jnp.where(valid, scene.half, PARK_HALF_M)
        geom_xmat = jax.vmap(jax.vmap(_rotation_z))(scene.yaw)
        # Columns: the camera's right, up and backward axes, turned to its heading.
        headings = poses[:, 2:3] + offsets[None]
        cam_xmat = jax.vmap(jax.vmap(_rotation_z))(headings) @ _CAMERA_AT_HEADING_0
        xyz = jnp.concatenate([poses[:, :2], jnp.full_like(poses[:, :1], camera.mount_height_m)], -1)
        cam_xpos = jnp.broadcast_to(xyz[:, None], (nworld, views, 3))
        # The BVH's bounds read the quaternions (Warp's own data), the ray tests the matrices.
        half_yaw = scene.yaw / 2
        zero = jnp.zeros_like(half_yaw)
        geom_xquat = jnp.stack([jnp.cos(half_yaw), zero, zero, jnp.sin(half_yaw)], -1)
        d = data.replace(geom_xpos=centre, geom_xmat=geom_xmat, cam_xpos=cam_xpos, cam_xmat=cam_xmat)
        d = d.replace(_impl=d._impl.replace(geom_xquat=geom_xquat))
        m = mx.replace(geom_size=half)
        d = mjx.refit_bvh(m, d, ctx.pytree())  # the BVH follows this batch's houses
        _, depth, seg, _ = mjx.render_with_segmentation(m, d, ctx.pytree())
        # Packed per world: camera after camera, each row-major (equal sizes).
        depth = depth.reshape(nworld, views, -1)
        geom = seg.reshape(nworld, views, depth.shape[-1], -1)[..., 0]
        box = jnp.where(geom >= 0, geom, -1).astype(jnp.int32)
        t = jnp.where(box >= 0, depth / cos, jnp.inf)
        return t.astype(jnp.float32), box

    return cast


def make_warp_views(max_boxes: int, camera: CameraSpec, nworld: int, view_offsets_rad: tuple[float, ...] = (0.0,)):
    """``render(scene, poses) -> View`` of V cameras in each of N worlds
    (fields with leading axes [N, V]), as ``render.render_view`` renders
    each: MuJoCo Warp finds the hits (``make_warp_cast``), ovgjax's own
    shading colours them (its textures and light, so RGB and keypoints are
    the JAX kernel's), and the id images come from the boxes' slots."""
    cast = make_warp_cast(max_boxes, camera, nworld, view_offsets_rad)
    offsets = jnp.asarray(view_offsets_rad, jnp.float32)

    def one(scene, pose, t, box):
        origin, dirs = camera_frame(pose, camera)
        return view_from_hits(scene, origin, dirs, t, box, camera)

    def per_world(scene, pose, t, box):
        poses = jnp.concatenate([jnp.broadcast_to(pose[:2], (offsets.shape[0], 2)), (pose[2] + offsets)[:, None]], -1)
        return jax.vmap(one, in_axes=(None, 0, 0, 0))(scene, poses, t, box)

    def render(scene: RenderScene, poses: jax.Array) -> View:
        t, box = cast(scene, poses)
        return jax.vmap(per_world)(scene, poses, t, box)

    return render


# What every command that needs the extra says without it.
MISSING = "MJX's Warp implementation is not installed here (pip install 'ovgjax[warp]')"


def available() -> bool:
    """Whether MJX's Warp implementation can run here: the ``warp-lang``
    package, which MJX's own copy of MuJoCo Warp needs."""
    from ovgjax.sim._mjx import mjx  # imported quietly

    return bool(mjx.warp.WARP_INSTALLED) and mjx.warp.mujoco_warp is not None


__all__ = ["MISSING", "available", "make_warp_cast", "make_warp_views"]
