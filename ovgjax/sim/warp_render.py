"""The front camera through MJX-Warp's batch renderer (optional: ``pip install 'ovgjax[warp]'``).

MuJoCo Warp ray-casts a BVH of each world's geoms on NVIDIA GPUs (and, slowly,
on Warp's CPU backend). Here every world is one house: a template model holds
``max_boxes`` box geoms and one camera, the boxes' sizes are a per-world
model field (``mjx.put_model(..., batch_sizes={"geom_size": nworld})``) and
their poses and the camera's are written straight into each world's data
(static boxes need no kinematics). Segmentation gives the geom id per pixel,
which is the box slot, so semantic, instance and material ids come from the
house's arrays as the JAX kernel's do. Depth is along the optical axis, as
ovgjax's, clipped to the camera's range the same way.

MuJoCo Warp's render context fixes the number of worlds and cannot be
vmapped: ``make_warp_front`` returns a function of the whole batch. RGB is
MuJoCo's shading of flat colours, not ovgjax's procedural textures, so only
depth and the id images are the JAX kernel's (``ovgjax bench warp`` checks
and times both on the same poses).

Padding boxes are parked 10 m below the floor with 1 mm sides: a geom 1 km
away (where ``scene_arrays`` parks them for the JAX kernel) leaves MuJoCo
Warp's renderer seeing nothing at all.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from ovgjax.sim.render import CameraSpec, RenderScene, _rotation_z
from ovgjax.sim.render import box_ids as house_box_ids

PARK_Z_M = -10.0
PARK_HALF_M = 1e-3
# Render contexts live as long as the process: a program dispatched with one
# runs after the Python call returns, and its FFI callback finds the context
# by key (a context collected meanwhile fails it with a KeyError).
_CONTEXTS: list = []
# The camera's (right, up, backward) axes as columns, at heading 0 (looking along +x).
_CAMERA_AT_HEADING_0 = jnp.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _template_xml(max_boxes: int, camera: CameraSpec) -> str:
    vfov = 2 * math.degrees(math.atan(math.tan(math.radians(camera.hfov_deg) / 2) * camera.height / camera.width))
    boxes = "".join(
        f'<geom name="box{i}" type="box" pos="0 0 {PARK_Z_M}" size="{PARK_HALF_M} {PARK_HALF_M} {PARK_HALF_M}"/>'
        for i in range(max_boxes)
    )
    return (
        f"<mujoco><worldbody>{boxes}"
        f'<camera name="front" pos="0 0 0" xyaxes="0 -1 0 0 0 1" fovy="{vfov}" '
        f'resolution="{camera.width} {camera.height}"/></worldbody></mujoco>'
    )


def make_warp_front(max_boxes: int, camera: CameraSpec, nworld: int):
    """``render(scene, poses) -> (depth float32[N, H, W], box int32[N, H, W])``
    of ``nworld`` = N houses at once (jittable, not vmappable).

    Args (of ``render``):
      scene: RenderScene with a leading axis N (one house per world);
      poses: float32[N, 3] (x m, y m, heading rad) of the camera, mounted at
        ``camera.mount_height_m``.

    ``box`` is the slot of the box each pixel sees, -1 for none.
    """
    import mujoco
    from mujoco import mjx

    model = mujoco.MjModel.from_xml_string(_template_xml(max_boxes, camera))
    mx = mjx.put_model(model, impl="warp", batch_sizes={"geom_size": nworld})
    one = mjx.make_data(model, impl="warp")
    data = jax.jit(jax.vmap(lambda _: mjx.forward(mx, one)))(jnp.arange(nworld))  # per-world Data, as MJX batches it
    ctx = mjx.create_render_context(model, nworld, render_rgb=False, render_depth=True, render_seg=True)
    _CONTEXTS.append(ctx)
    lo, hi = camera.min_depth_m, camera.max_depth_m

    def render(scene: RenderScene, poses: jax.Array) -> tuple[jax.Array, jax.Array]:
        valid = scene.valid[..., None]
        centre = jnp.where(valid, scene.centre, jnp.array([0.0, 0.0, PARK_Z_M]))
        half = jnp.where(valid, scene.half, PARK_HALF_M)
        geom_xmat = jax.vmap(jax.vmap(_rotation_z))(scene.yaw)
        # Columns: the camera's right, up and backward axes, turned to its heading.
        cam_xmat = (jax.vmap(_rotation_z)(poses[:, 2]) @ _CAMERA_AT_HEADING_0)[:, None]
        cam_xpos = jnp.concatenate([poses[:, :2], jnp.full_like(poses[:, :1], camera.mount_height_m)], -1)[:, None]
        # The BVH's bounds read the quaternions (Warp's own data), the ray tests the matrices.
        half_yaw = scene.yaw / 2
        zero = jnp.zeros_like(half_yaw)
        geom_xquat = jnp.stack([jnp.cos(half_yaw), zero, zero, jnp.sin(half_yaw)], -1)
        d = data.replace(geom_xpos=centre, geom_xmat=geom_xmat, cam_xpos=cam_xpos, cam_xmat=cam_xmat)
        d = d.replace(_impl=d._impl.replace(geom_xquat=geom_xquat))
        m = mx.replace(geom_size=half)
        d = mjx.refit_bvh(m, d, ctx.pytree())  # the BVH follows this batch's houses
        _, depth, seg, _ = mjx.render_with_segmentation(m, d, ctx.pytree())
        depth = depth.reshape(nworld, camera.height, camera.width)
        geom = seg.reshape(nworld, camera.height, camera.width, -1)[..., 0]
        box = jnp.where(geom >= 0, geom, -1).astype(jnp.int32)
        # No hit reads 0; the JAX kernel clips a miss to the far end of the range.
        depth = jnp.where(box >= 0, jnp.clip(depth, lo, hi), hi)
        return depth.astype(jnp.float32), box

    return render


def box_ids(scene: RenderScene, box: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(semantic, instance, material) int32[N, H, W] of the boxes ``box`` shows
    in each world's house, as ``render_view`` gives them (``render.box_ids``)."""
    return jax.vmap(house_box_ids)(scene, box)


def available() -> bool:
    """Whether MJX's Warp implementation can be imported here."""
    try:
        import mujoco_warp  # noqa: F401
        import warp  # noqa: F401
    except ImportError:
        return False
    return True


__all__ = ["available", "box_ids", "make_warp_front"]
