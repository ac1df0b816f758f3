"""The MJX world: one template model, per-house box geoms, a planar base.

The template holds ``max_physics_boxes`` box geoms on the world body and the
agent, a vertical capsule (radius ``AGENT.radius_m``, from 2 cm to
``AGENT.height_m`` above the floor) on x / y slide joints and a yaw hinge,
driven by force-limited velocity actuators. A batch of houses is one
``jax.vmap`` over the per-house geom fields (``geom_pos``, ``geom_quat``,
``geom_size``, ``geom_rbound``): MJX's domain-randomisation pattern.

Only boxes that can touch the base go into the physics model: walls and
objects whose height range meets the capsule's (``blocks_agent``). They are
cut into pieces no longer than ``max_piece_m`` and clipped to ``clip_top_m``
so that their bounding spheres are small: MJX's broad phase keeps the
``max_geom_pairs`` pairs with the nearest bounding spheres, and a long wall's
large sphere would otherwise crowd out a nearby chair. Floors, ceilings and
wall-mounted objects above the base are rendered but not simulated. Unused
geoms are parked 100 m below the floor with a 1 cm size.

Boxes collide only with the agent (contype/conaffinity bits), never with each
other. The model of one action holds only the ``contact_boxes`` pieces
nearest the base (:func:`nearest_pieces`): an action moves the base well
under a metre, so the pieces beyond those can take no part in its contacts,
and MJX's kinematics and broad phase then cost per nearby piece, not per
piece of the house.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from ovgjax.config import AGENT
from ovgjax.geometry import rotate
from ovgjax.scene.arrays import SceneArrays
from ovgjax.scene.house import blocks_agent
from ovgjax.sim._mjx import mjx

_PARK_Z = -100.0
_PARK_SIZE = 0.01


@dataclass(frozen=True)
class PhysicsConfig:
    """Static settings of the physics model and of one action's sub-steps.

    Attributes:
      max_physics_boxes: box geoms in the template (a house needing more
        raises ValueError).
      max_piece_m: longest horizontal side of a physics box piece.
      clip_top_m: physics boxes are clipped to this height (above the base).
      timestep_s: physics time step; substeps: steps per discrete action.
      max_speed_mps, max_turn_rps: speed limits of the base (enough to
        deliver the actuation noise's largest moves, about 0.5 m, in one
        action).
      force_limit_n: actuator force limit (what stops the base at a wall).
      base_mass_kg: mass of the base; yaw_armature: extra yaw inertia.
      kv_linear, kv_yaw: velocity-actuator gains (Euler-stable for the step).
      friction: sliding friction of every contact (low: the base slides along
        walls).
      solref_timeconst_s, solimp: contact softness (MuJoCo solref / solimp).
      contact_boxes: box geoms in the template: each action's model holds
        the pieces nearest the base (0: every piece, ``max_physics_boxes``).
      max_geom_pairs, max_contact_points: MJX broad-phase and contact caps.
      solver_iterations, ls_iterations: MJX's constraint solver runs at most
        ``solver_iterations`` Newton iterations, each with a line search of
        ``ls_iterations`` steps. Under ``vmap`` the line search (a scan of
        conditionals) evaluates every one of its steps, so it multiplies the
        cost of each contact step; MuJoCo's 100 / 50 are more than this
        problem needs. With 16 / 8 the solver never reaches its iteration
        cap, and trajectories along walls differ from the 100 / 50 ones by
        about as much as a 1 mm change of the start pose makes them differ
        (sliding contact is chaotic; ``tests/test_sim.py``); 6 / 6 diverges.
    """

    max_physics_boxes: int = 640
    contact_boxes: int = 32
    max_piece_m: float = 1.0
    clip_top_m: float = 1.0
    timestep_s: float = 0.01
    substeps: int = 16
    max_speed_mps: float = 5.0
    max_turn_rps: float = 8.0
    force_limit_n: float = 300.0
    base_mass_kg: float = 2.0
    yaw_armature: float = 0.1
    kv_linear: float = 150.0
    kv_yaw: float = 5.0
    friction: float = 0.05
    solref_timeconst_s: float = 0.02
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    max_geom_pairs: int = 16
    max_contact_points: int = 8
    solver_iterations: int = 16
    ls_iterations: int = 8


class PhysicsBoxes(NamedTuple):
    """A house's physics geoms, padded to ``max_physics_boxes`` (P).

    Attributes:
      pos: float32[P, 3] centres (m); quat: float32[P, 4] (w, x, y, z);
      size: float32[P, 3] half-sizes (m); rbound: float32[P] bounding radii;
      valid: bool[P] False for parked geoms.
    """

    pos: np.ndarray
    quat: np.ndarray
    size: np.ndarray
    rbound: np.ndarray
    valid: np.ndarray


def template_xml(cfg: PhysicsConfig) -> str:
    """MJCF of the template world (boxes parked) and the agent."""
    half_len = 0.5 * (AGENT.height_m - 0.02) - AGENT.radius_m
    centre_z = 0.02 + 0.5 * (AGENT.height_m - 0.02)
    boxes = "\n".join(
        f'    <geom name="box{i}" type="box" size="{_PARK_SIZE} {_PARK_SIZE} {_PARK_SIZE}" '
        f'pos="0 0 {_PARK_Z}" contype="1" conaffinity="2" material="surface"/>'
        for i in range(cfg.contact_boxes or cfg.max_physics_boxes)
    )
    f = cfg.force_limit_n
    s0, s1, s2 = cfg.solimp
    return f"""<mujoco model="ovgjax">
  <option timestep="{cfg.timestep_s}" gravity="0 0 0" integrator="Euler" iterations="{cfg.solver_iterations}"
          ls_iterations="{cfg.ls_iterations}"/>
  <custom>
    <numeric name="max_geom_pairs" data="{cfg.max_geom_pairs}"/>
    <numeric name="max_contact_points" data="{cfg.max_contact_points}"/>
  </custom>
  <asset><material name="surface" rgba="0.8 0.8 0.8 1"/></asset>
  <default>
    <geom friction="{cfg.friction} 0.005 0.0001" solref="{cfg.solref_timeconst_s} 1"
          solimp="{s0} {s1} {s2}"/>
  </default>
  <worldbody>
{boxes}
    <body name="agent" pos="0 0 {centre_z}">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1" armature="{cfg.yaw_armature}"/>
      <geom name="base" type="capsule" size="{AGENT.radius_m} {half_len}"
            mass="{cfg.base_mass_kg}" contype="2" conaffinity="1" material="surface"/>
    </body>
  </worldbody>
  <actuator>
    <velocity joint="x" kv="{cfg.kv_linear}" forcelimited="true" forcerange="-{f} {f}"/>
    <velocity joint="y" kv="{cfg.kv_linear}" forcelimited="true" forcerange="-{f} {f}"/>
    <velocity joint="yaw" kv="{cfg.kv_yaw}"/>
  </actuator>
</mujoco>
"""


def make_template(cfg: PhysicsConfig) -> tuple[mujoco.MjModel, mjx.Model]:
    """The template as a MuJoCo model and its MJX device copy."""
    model = mujoco.MjModel.from_xml_string(template_xml(cfg))
    return model, mjx.put_model(model)


def physics_boxes(scene: SceneArrays, cfg: PhysicsConfig) -> PhysicsBoxes:
    """Host side: the scene's agent-height obstacles as cut, clipped geoms.

    Args:
      scene: one house's scene arrays (numpy).

    Raises:
      ValueError: when the pieces exceed ``cfg.max_physics_boxes``.
    """
    pieces = []
    for i in np.flatnonzero(scene.valid):
        cz, hz = float(scene.centre[i, 2]), float(scene.half[i, 2])
        bottom, top = cz - hz, cz + hz
        if not blocks_agent(bottom, top):
            continue
        bottom, top = max(bottom, 0.0), min(top, cfg.clip_top_m)
        hx, hy = float(scene.half[i, 0]), float(scene.half[i, 1])
        yaw = float(scene.yaw[i])
        nx = max(1, math.ceil(2 * hx / cfg.max_piece_m - 1e-9))
        ny = max(1, math.ceil(2 * hy / cfg.max_piece_m - 1e-9))
        for a in range(nx):
            for b in range(ny):
                u = -hx + (2 * a + 1) * hx / nx  # piece centre in the box frame
                v = -hy + (2 * b + 1) * hy / ny
                x, y = np.asarray(scene.centre[i, :2], np.float64) + rotate((u, v), yaw, np)
                pieces.append(((x, y, 0.5 * (bottom + top)), (hx / nx, hy / ny, 0.5 * (top - bottom)), yaw))
    p = cfg.max_physics_boxes
    if len(pieces) > p:
        raise ValueError(f"house needs {len(pieces)} physics boxes, more than max_physics_boxes={p}")
    pos = np.zeros((p, 3), np.float32)
    pos[:, 2] = _PARK_Z
    size = np.full((p, 3), _PARK_SIZE, np.float32)
    quat = np.tile(np.array([1, 0, 0, 0], np.float32), (p, 1))
    valid = np.zeros(p, bool)
    for k, (centre, half, yaw) in enumerate(pieces):
        pos[k], size[k], valid[k] = centre, half, True
        quat[k] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    return PhysicsBoxes(pos, quat, size, np.linalg.norm(size, axis=1).astype(np.float32), valid)


def nearest_pieces(boxes: PhysicsBoxes, xy: jax.Array, k: int) -> PhysicsBoxes:
    """The ``k`` pieces whose bounding circles come nearest ``xy`` float32[2]
    (parked ones last), as a PhysicsBoxes of k rows (jit/vmap-able)."""
    gap = jnp.linalg.norm(boxes.pos[:, :2] - xy, axis=-1) - boxes.rbound
    _, idx = jax.lax.top_k(-jnp.where(boxes.valid, gap, jnp.inf), k)
    return PhysicsBoxes(*(x[idx] for x in boxes))


def house_model(template: mjx.Model, boxes: PhysicsBoxes) -> mjx.Model:
    """The template with one house's boxes in geoms 0..P-1 (jit/vmap-able).

    Args:
      template: from :func:`make_template`; boxes: device or host arrays of one
        house (vmap over a batch of them).
    """
    p = boxes.pos.shape[0]
    return template.tree_replace(
        {
            "geom_pos": template.geom_pos.at[:p].set(boxes.pos),
            "geom_quat": template.geom_quat.at[:p].set(boxes.quat),
            "geom_size": template.geom_size.at[:p].set(boxes.size),
            "geom_rbound": template.geom_rbound.at[:p].set(boxes.rbound),
        }
    )


def to_device(boxes: PhysicsBoxes) -> PhysicsBoxes:
    """PhysicsBoxes as JAX arrays."""
    return PhysicsBoxes(*(jnp.asarray(x) for x in boxes))


def contact_active(data: mjx.Data) -> jax.Array:
    """bool[]: some contact of the agent is touching (distance <= 1 mm)."""
    dist = data._impl.contact.dist if hasattr(data, "_impl") else data.contact.dist
    return jnp.any(dist <= 1e-3)
