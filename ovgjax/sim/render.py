"""Ray-cast sensors: a batched ray-box kernel, pinhole cameras, shading.

Every ray is tested against every box of the house (the slab test in the
box's own frame) in chunks of boxes under ``lax.scan``, keeping the nearest
hit. From the hit come depth (along the optical axis, like Habitat's depth
sensor), the semantic class and instance of the box, and RGB: the box
material's colour times a procedural texture evaluated at the *world* hit
point (so keypoints stay put when the camera moves) times Lambert shading
under a fixed light.

Camera frame: x forward (the heading), y left, z up. Pixel (row 0, col 0) is
top-left. The panorama is ``PANORAMA.num_views`` pinhole views of
``PANORAMA.view_deg`` each; view k looks at heading ``offset + k * 30 deg``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.config import AGENT, CAMERA, PANORAMA
from ovgjax.scene.arrays import SceneArrays
from ovgjax.scene.vocab import vocab

# Floating-point operations of one ray-box test in ``_slab`` (counted by
# hand: 3 sub + 4 mul + 2 add for the rotated origin, 4 mul + 2 add for the
# rotated direction, 3 div, 6 sub + 6 mul for the slabs, 9 min/max for the
# interval, 2 compares): the figure ``ovgjax bench sim`` divides by.
FLOPS_PER_RAY_BOX = 41
# The same for one column-footprint test in ``column_candidates`` (4 mul + 2
# add for the rotated direction, 4 sub + 4 div for the slabs, 4 min/max and
# 2 more for the interval, 3 compares).
FLOPS_PER_COLUMN_BOX = 23

_PATTERNS = ("noise", "planks", "tiles", "checker", "stripes", "bricks", "veins")


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera: image size, horizontal field of view, depth range."""

    width: int = CAMERA.width
    height: int = CAMERA.height
    hfov_deg: float = CAMERA.hfov_deg
    min_depth_m: float = CAMERA.min_depth_m
    max_depth_m: float = CAMERA.max_depth_m
    mount_height_m: float = AGENT.camera_height_m

    @property
    def focal_px(self) -> float:
        return 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2)

    def measured(self, depth):
        """Where a depth reading (array or scalar, numpy or jax) was measured:
        inside the range, not clipped at its ends (nor 0, noise's no reading)."""
        return (depth > self.min_depth_m + 1e-3) & (depth < self.max_depth_m - 1e-3)


def panorama_view_spec(view_width: int = 32, view_height: int = 48) -> CameraSpec:
    """One panorama view: ``PANORAMA.view_deg`` wide, square pixels."""
    return CameraSpec(width=view_width, height=view_height, hfov_deg=PANORAMA.view_deg)


class RenderScene(NamedTuple):
    """Device arrays of one house for rendering (see ``SceneArrays``).

    Attributes:
      centre, half: float32[B, 3]; yaw: float32[B]; cos_yaw, sin_yaw:
      float32[B] its cosine and sine, computed once per house (inside the
      kernels XLA:CPU would call the scalar libm ``sincosf`` for every ray,
      column or pixel that reads a box's rotation); class_id, instance_id,
      material_id, room_type: int32[B]; valid: bool[B]; rgb: float32[B, 3] material colour in
      [0, 1]; pattern: int32[B] texture pattern id; scale: float32[B] texture period (m).
    """

    centre: jax.Array
    half: jax.Array
    yaw: jax.Array
    cos_yaw: jax.Array
    sin_yaw: jax.Array
    class_id: jax.Array
    instance_id: jax.Array
    material_id: jax.Array
    room_type: jax.Array
    valid: jax.Array
    rgb: jax.Array
    pattern: jax.Array
    scale: jax.Array


def render_scene(scene: SceneArrays) -> RenderScene:
    """Host side: scene arrays plus per-box material look-ups, as device arrays."""
    v = vocab()
    mat = np.maximum(scene.material_id, 0)
    pattern_ids = np.array([_PATTERNS.index(p) for p in v.material_pattern], np.int32)
    yaw = jnp.asarray(scene.yaw)
    return RenderScene(
        centre=jnp.asarray(scene.centre),
        half=jnp.asarray(scene.half),
        yaw=yaw,
        # XLA's own cos and sin, as the kernels computed them before they were hoisted here.
        cos_yaw=jnp.cos(yaw),
        sin_yaw=jnp.sin(yaw),
        class_id=jnp.asarray(scene.class_id),
        instance_id=jnp.asarray(scene.instance_id),
        material_id=jnp.asarray(scene.material_id),
        room_type=jnp.asarray(scene.room_type),
        valid=jnp.asarray(scene.valid),
        rgb=jnp.asarray(v.material_rgb[mat].astype(np.float32) / 255.0),
        pattern=jnp.asarray(pattern_ids[mat]),
        scale=jnp.asarray(v.material_scale_m[mat]),
    )


class View(NamedTuple):
    """One rendered view.

    Attributes:
      rgb: uint8[H, W, 3]; depth: float32[H, W] metres along the optical axis,
      clipped to the camera's range (no hit reads the maximum);
      semantic: int32[H, W] class id (-1: no hit); instance: int32[H, W]
      (0: no hit); material: int32[H, W] material id (-1: no hit); room:
      int32[H, W] type (``ROOM_TYPES``) of the room the hit box belongs to
      (-1: no hit, or a box of no room). The ids are the simulation's
      truth: encoders and detectors stand in for perception of them, an
      agent reads none directly.
    """

    rgb: jax.Array
    depth: jax.Array
    semantic: jax.Array
    instance: jax.Array
    material: jax.Array
    room: jax.Array


def camera_rays(spec: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
    """Unit ray directions in the camera frame and their cosines to the axis.

    Returns:
      (dirs float32[H*W, 3] (x forward, y left, z up), cos float32[H*W]).
    """
    f = spec.focal_px
    cols = np.arange(spec.width) + 0.5 - 0.5 * spec.width
    rows = np.arange(spec.height) + 0.5 - 0.5 * spec.height
    r, c = np.meshgrid(rows, cols, indexing="ij")
    d = np.stack([np.full_like(c, f), -c, -r], -1).reshape(-1, 3)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return d.astype(np.float32), d[:, 0].astype(np.float32)


def _away_from_zero(d):
    """``d`` with components nearer 0 than 1e-9 moved to +-1e-9 (slab divisions)."""
    return jnp.where(jnp.abs(d) < 1e-9, jnp.where(d < 0, -1e-9, 1e-9), d)


def _slab(o, d, centre, half, cos_yaw, sin_yaw):
    """Entry/exit distances of rays in boxes (broadcasting over the leading
    axes; ``o``, ``d``, ``centre``, ``half`` end in an axis of 3), the entry
    axis (0, 1, 2: the box's local x, y or z slab) and the ray's local
    direction along it.

    Written one axis at a time: as [..., 3] stacks with reductions over the
    last axis it ran several times slower on XLA:CPU; the arithmetic is the
    same, so are the results, bit for bit.
    """
    rel = [o[..., i] - centre[..., i] for i in range(3)]
    lo_o = (cos_yaw * rel[0] + sin_yaw * rel[1], -sin_yaw * rel[0] + cos_yaw * rel[1], rel[2])
    lo_d = (cos_yaw * d[..., 0] + sin_yaw * d[..., 1], -sin_yaw * d[..., 0] + cos_yaw * d[..., 1], d[..., 2])
    near, far = [], []
    for i in range(3):
        inv = 1.0 / _away_from_zero(lo_d[i])
        t1 = (-half[..., i] - lo_o[i]) * inv
        t2 = (half[..., i] - lo_o[i]) * inv
        near.append(jnp.minimum(t1, t2))
        far.append(jnp.maximum(t1, t2))
    t_near = jnp.maximum(jnp.maximum(near[0], near[1]), near[2])
    t_far = jnp.minimum(jnp.minimum(far[0], far[1]), far[2])
    # The first axis of the largest entry, as argmax picks it.
    first = (near[0] >= near[1]) & (near[0] >= near[2])
    second = ~first & (near[1] >= near[2])
    axis = jnp.where(first, 0, jnp.where(second, 1, 2))
    d_axis = jnp.where(first, lo_d[0], jnp.where(second, lo_d[1], lo_d[2]))
    return t_near, t_far, axis, d_axis


def _box_chunks(scene: RenderScene, chunk: int):
    """The house's boxes padded to a multiple of ``chunk`` and split into
    chunks: (centre, half, cos yaw, sin yaw, valid, index), each [n/chunk, chunk, ...]."""
    n = scene.centre.shape[0]
    pad = (-n) % chunk
    fields = [scene.centre, scene.half, scene.cos_yaw, scene.sin_yaw, scene.valid]
    if pad:
        fields = [jnp.concatenate([f, jnp.zeros((pad, *f.shape[1:]), f.dtype)]) for f in fields]
    ids = jnp.arange(n + pad, dtype=jnp.int32)
    return tuple(f.reshape(-1, chunk, *f.shape[1:]) for f in (*fields, ids))


def _hit_distance(t_near, t_far, valid):
    """Distance to each box a ray enters ahead of it (``_slab``'s interval), +inf where it misses."""
    return jnp.where(valid & (t_far >= t_near) & (t_near > 1e-4), t_near, jnp.inf)


def _nearest_in_chunk(origin, dirs, best, xs):
    """Fold one chunk of boxes into the nearest hit so far (t float32[R], box int32[R])."""
    best_t, best_i = best
    centre, half, c, s, valid, idx = xs
    t_near, t_far, _, _ = _slab(origin[None, None], dirs[:, None], centre[None], half[None], c[None], s[None])
    t = _hit_distance(t_near, t_far, valid[None])
    # Two reductions rather than argmin + gather: each fuses with the slab
    # test, so no [rays, chunk] array has to be written to memory.
    t_min = jnp.min(t, axis=1)
    k = jnp.argmin(t, axis=1)
    better = t_min < best_t
    return jnp.where(better, t_min, best_t), jnp.where(better, idx[k], best_i)


def _no_hits(rays: int) -> tuple[jax.Array, jax.Array]:
    return jnp.full(rays, jnp.inf, jnp.float32), jnp.full(rays, -1, jnp.int32)


def cast_rays(scene: RenderScene, origin: jax.Array, dirs: jax.Array, chunk: int = 64) -> tuple[jax.Array, jax.Array]:
    """Nearest box hit of each ray, every ray tested against every box: the
    reference kernel (``cast_view`` is the culled one).

    Args:
      scene: one house; origin: float32[3] world ray origin; dirs: float32[R, 3]
        world unit directions; chunk: static boxes per scan step.

    Returns:
      (t float32[R] distance to the hit, +inf for none; box int32[R], -1 none;
      of boxes hit at the same distance, the lowest index).
    """
    best, _ = jax.lax.scan(
        lambda b, xs: (_nearest_in_chunk(origin, dirs, b, xs), None), _no_hits(dirs.shape[0]), _box_chunks(scene, chunk)
    )
    return best


# Footprints are widened by this much (m) when choosing a column's candidate
# boxes, so rounding can only add candidates, never drop one, and a box left
# out lies strictly beyond the certified distance.
_COLUMN_MARGIN_M = 1e-3


def column_candidates(scene: RenderScene, origin_xy: jax.Array, col_dirs: jax.Array, k: int):
    """The ``k`` boxes whose footprints each image column's vertical plane
    meets first, nearest entry first.

    Houses are 2.5-D (boxes turn only about z), and the rays of one pinhole
    column share one horizontal direction, so a box can be hit by a pixel of
    the column only if the column's 2-D ray crosses the box's footprint.

    Args:
      scene: one house; origin_xy: float32[2]; col_dirs: float32[W, 2] unit
        horizontal directions of the columns; k: static candidates per column.

    Returns:
      (box int32[W, k], used bool[W, k] False where fewer than k boxes are
      crossed, beyond float32[W] the horizontal entry distance of the nearest
      box left out, +inf when none is).
    """
    box, entry = _ranked_candidates(scene, origin_xy, col_dirs, k)
    return box, jnp.isfinite(entry[:, :k]), entry[:, k]


def _ranked_candidates(scene: RenderScene, origin_xy: jax.Array, col_dirs: jax.Array, n: int):
    """(box int32[W, n], entry float32[W, n + 1]): the ``n`` boxes each
    column's plane crosses first, by horizontal entry distance (footprints
    widened by ``_COLUMN_MARGIN_M``), and the entry of each, then of the next
    box left out; +inf where fewer boxes are crossed."""
    cy, sy = scene.cos_yaw, scene.sin_yaw
    rel = origin_xy[None] - scene.centre[:, :2]
    ox = cy * rel[:, 0] + sy * rel[:, 1]
    oy = -sy * rel[:, 0] + cy * rel[:, 1]
    dx = cy[None] * col_dirs[:, :1] + sy[None] * col_dirs[:, 1:]
    dy = -sy[None] * col_dirs[:, :1] + cy[None] * col_dirs[:, 1:]
    h = scene.half[:, :2] + _COLUMN_MARGIN_M

    def slab(o, d, half):
        # The near and the far face by the direction's sign, one division
        # each: a division read twice (as min and max of the two faces) is
        # not duplicated into both readers, and XLA:CPU then writes every
        # [columns, boxes] intermediate to memory, 2-3x slower.
        safe = _away_from_zero(d)
        face = jnp.where(safe > 0, half, -half)
        return (-face - o) / safe, (face - o) / safe

    nx, fx = slab(ox[None], dx, h[None, :, 0])
    ny, fy = slab(oy[None], dy, h[None, :, 1])
    s_in = jnp.maximum(jnp.maximum(nx, ny), 0.0)
    s_out = jnp.minimum(fx, fy)
    # Crossed ahead of the origin (leaving through the origin's own point
    # counts too: a superset, which certification allows).
    entry = jnp.where(scene.valid[None] & (s_out >= s_in), s_in, jnp.inf)
    n1 = min(n + 1, entry.shape[1])
    # The barrier keeps every use of the selection a slice from its start, so
    # XLA:CPU runs it as its TopK routine; reading the (n+1)-th alone made it a
    # full stable sort of every column's boxes, 10x slower.
    neg, box = jax.lax.optimization_barrier(jax.lax.top_k(-entry, n1))
    if n1 <= n:  # fewer boxes than ranks: pad (never crossed)
        pad = n + 1 - n1
        neg = jnp.concatenate([neg, jnp.full((neg.shape[0], pad), -jnp.inf)], 1)
        box = jnp.concatenate([box, jnp.zeros((box.shape[0], pad), box.dtype)], 1)
    return box[:, :n], -neg


# Pixels of one view that the fallback casts against every box at a time.
_FALLBACK_PIXELS = 64


def cast_view(
    scene: RenderScene, origin: jax.Array, dirs: jax.Array, k: int, chunk: int = 64, rounds: int = 4
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Nearest box hit of each pixel of one pinhole view, testing only the
    boxes each column's plane crosses first (``column_candidates``); equal to
    ``cast_rays``.

    A pixel's hit is certified when it lies nearer than the column's nearest
    box not yet tested. Each column's candidates are tested in rounds of
    ``k``, nearest first, while some pixel of the view is not certified (at
    most ``rounds``, so ``k * rounds`` boxes a column); a pixel still not
    certified then (its column crosses more boxes before its hit) is cast
    against every box, ``_FALLBACK_PIXELS`` at a time. Candidates are
    tested one at a time over the whole view, so no [pixels, candidates]
    array is formed, and of boxes at equal distance the lowest index wins,
    so the result is the brute-force one bit for bit.

    Args:
      scene: one house; origin: float32[3]; dirs: float32[H, W, 3] world unit
        directions with a positive horizontal part; k: static candidates per
        column and round; chunk: static boxes per step of the fallback;
        rounds: static most rounds of ``k`` candidates.

    Returns:
      (t float32[H*W], box int32[H*W], fell_back bool[] some pixel needed
      the fallback).
    """
    hw = dirs.shape[0] * dirs.shape[1]
    horiz = jnp.linalg.norm(dirs[..., :2], axis=-1)
    col = dirs[0, :, :2] / horiz[0, :, None]
    box, entry = _ranked_candidates(scene, origin[:2], col, k * rounds)
    used = jnp.isfinite(entry[:, :-1])
    centre, half = scene.centre[box], scene.half[box]
    cy, sy = scene.cos_yaw[box], scene.sin_yaw[box]

    def test(r, best):
        """Fold the rank-``r`` candidate of every column into each pixel's nearest hit."""
        best_t, best_i = best
        b = box[:, r]
        t_near, t_far, _, _ = _slab(
            origin[None, None], dirs, centre[None, :, r], half[None, :, r], cy[None, :, r], sy[None, :, r]
        )
        t = _hit_distance(t_near, t_far, used[None, :, r])
        better = (t < best_t) | ((t == best_t) & (b[None] < best_i))
        return jnp.where(better, t, best_t), jnp.where(better, b[None], best_i)

    def more(c):
        j, _, certified = c
        return (j < rounds) & ~jnp.all(certified)

    def round_(c):
        j, best, _ = c
        best = jax.lax.fori_loop(j * k, (j + 1) * k, test, best)
        nxt = jax.lax.dynamic_index_in_dim(entry, (j + 1) * k, axis=1, keepdims=False)
        return j + 1, best, best[0] * horiz <= nxt[None]

    shape = dirs.shape[:2]
    start = (jnp.full(shape, jnp.inf, jnp.float32), jnp.full(shape, -1, jnp.int32))
    _, (t, hit), certified = jax.lax.while_loop(more, round_, (jnp.int32(0), start, jnp.zeros(shape, bool)))
    t, hit, need = t.reshape(hw), hit.reshape(hw), ~certified.reshape(hw)
    fell_back = jnp.any(need)
    flat = dirs.reshape(hw, 3)

    def fallback(c):
        t, hit, need = c
        idx = jnp.nonzero(need, size=_FALLBACK_PIXELS, fill_value=hw)[0]
        ft, fh = cast_rays(scene, origin, flat[jnp.minimum(idx, hw - 1)], chunk)
        return t.at[idx].set(ft, mode="drop"), hit.at[idx].set(fh, mode="drop"), need.at[idx].set(False, mode="drop")

    t, hit, _ = jax.lax.while_loop(lambda c: jnp.any(c[2]), fallback, (t, hit, need))
    return t, hit, fell_back


def _hash2(i, j):
    """Deterministic pseudo-random value in [0, 1) per integer lattice point
    (float32 arrays of whole numbers): an integer mix of the two, the same on
    every backend and in every program. (The sine hash it replaces took the
    sine of arguments up to ~1e5 rad, which XLA evaluates with libm in one
    program and with its own vectorised approximation in another, so the
    same pixel could get another colour.)"""
    h = i.astype(jnp.int32).astype(jnp.uint32) * jnp.uint32(0x9E3779B1)
    h = h ^ (j.astype(jnp.int32).astype(jnp.uint32) * jnp.uint32(0x85EBCA77))
    h = (h ^ (h >> 15)) * jnp.uint32(0x2C1B3C6D)
    h = (h ^ (h >> 12)) * jnp.uint32(0x297A2D39)
    h = h ^ (h >> 15)
    return (h >> 8).astype(jnp.float32) * jnp.float32(1.0 / (1 << 24))


def _texture(pattern, u, v, scale):
    """Brightness factor of the material texture at world surface coords (u, v)."""
    su, sv = u / scale, v / scale
    iu, iv = jnp.floor(su), jnp.floor(sv)
    fu, fv = su - iu, sv - iv
    fine = 0.92 + 0.16 * _hash2(jnp.floor(u / 0.02), jnp.floor(v / 0.02))
    noise = 0.85 + 0.3 * _hash2(iu, iv)
    planks = (0.78 + 0.3 * _hash2(iv, jnp.floor(su / 6.0))) * jnp.where(fv < 0.05, 0.6, 1.0)
    tiles = jnp.where((fu < 0.06) | (fv < 0.06), 0.55, 0.95 + 0.1 * _hash2(iu, iv))
    checker = jnp.where((iu + iv) % 2 == 0, 0.78, 1.1)
    stripes = jnp.where(fu < 0.5, 0.85, 1.1)
    row = jnp.floor(sv * 2.0)
    bu = su + 0.5 * (row % 2)
    bricks = jnp.where(((sv * 2.0) % 1.0 < 0.1) | ((bu % 1.0) < 0.05), 0.55, 0.85 + 0.25 * _hash2(jnp.floor(bu), row))
    veins = 0.9 + 0.15 * jnp.sin((su + 0.5 * jnp.sin(3.0 * sv)) * 6.0)
    table = jnp.stack([noise, planks, tiles, checker, stripes, bricks, veins])
    return fine * jnp.take_along_axis(table, pattern[None], 0)[0]


_LIGHT = np.array([0.3, 0.5, 0.81], np.float32) / np.linalg.norm([0.3, 0.5, 0.81])


def shade(scene: RenderScene, origin, dirs, t, box) -> tuple[jax.Array, jax.Array]:
    """RGB (float32[R, 3] in [0, 1]) and world normals (float32[R, 3]) of hits."""
    b = jnp.maximum(box, 0)
    c, s = scene.cos_yaw[b], scene.sin_yaw[b]
    _, _, axis, d_axis = _slab(origin[None], dirs, scene.centre[b], scene.half[b], c, s)
    sign = -jnp.sign(d_axis)
    n_local = jax.nn.one_hot(axis, 3) * sign[:, None]
    # ``rotate`` by the box's yaw, with its cosine and sine looked up.
    nx = c * n_local[:, 0] - s * n_local[:, 1]
    ny = s * n_local[:, 0] + c * n_local[:, 1]
    normal = jnp.concatenate([jnp.stack([nx, ny], -1), n_local[:, 2:]], -1)
    t_safe = jnp.where(jnp.isfinite(t), t, 0.0)
    p = origin[None] + dirs * t_safe[:, None]
    vertical = jnp.abs(normal[:, 2]) > 0.5
    # Surface coordinates in world metres: (x, y) on horizontal faces, (along
    # the face, z) on vertical ones.
    u = jnp.where(vertical, p[:, 0], -normal[:, 1] * p[:, 0] + normal[:, 0] * p[:, 1])
    v = jnp.where(vertical, p[:, 1], p[:, 2])
    tex = _texture(scene.pattern[b], u, v, scene.scale[b])
    light = 0.5 + 0.5 * jnp.abs(normal @ jnp.asarray(_LIGHT))
    rgb = scene.rgb[b] * (tex * light)[:, None]
    sky = jnp.array([0.75, 0.8, 0.85], jnp.float32)
    return jnp.where((box >= 0)[:, None], jnp.clip(rgb, 0.0, 1.0), sky), normal


def _rotation_z(heading):
    c, s = jnp.cos(heading), jnp.sin(heading)
    return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def camera_frame(pose: jax.Array, spec: CameraSpec) -> tuple[jax.Array, jax.Array]:
    """(origin float32[3], world unit ray directions float32[H*W, 3] in pixel
    order) of a camera at ``pose`` (x m, y m, heading rad), mounted at
    ``spec.mount_height_m``."""
    dirs_cam, _ = camera_rays(spec)
    dirs = jnp.asarray(dirs_cam) @ _rotation_z(pose[2]).T
    return jnp.array([pose[0], pose[1], spec.mount_height_m], jnp.float32), dirs


def box_ids(scene: RenderScene, box: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """(semantic, instance, material, room type) int32 of the boxes ``box``
    (int32, any shape; -1 for none) shows in one house: -1, 0, -1 and -1
    where it shows none."""
    b = jnp.maximum(box, 0)
    hit = box >= 0
    return (
        jnp.where(hit, scene.class_id[b], -1),
        jnp.where(hit, scene.instance_id[b], 0),
        jnp.where(hit, scene.material_id[b], -1),
        jnp.where(hit, scene.room_type[b], -1),
    )


@functools.partial(jax.jit, static_argnames=("spec", "chunk", "candidates"))
def render_view(
    scene: RenderScene, pose: jax.Array, spec: CameraSpec = CameraSpec(), chunk: int = 64, candidates: int = 0
) -> View:
    """Render one camera at ``pose``.

    Args:
      scene: one house; pose: float32[3] (x m, y m, heading rad) of the camera
        (mounted at ``spec.mount_height_m``); spec: static camera; chunk:
        static boxes per scan step; candidates: static boxes tested per image
        column (``cast_view``), 0 to test every box (``cast_rays``); both
        give the same image.
    """
    origin, dirs = camera_frame(pose, spec)
    if candidates:
        t, box, _ = cast_view(scene, origin, dirs.reshape(spec.height, spec.width, 3), candidates, chunk)
    else:
        t, box = cast_rays(scene, origin, dirs, chunk)
    return view_from_hits(scene, origin, dirs, t, box, spec)


def view_from_hits(scene: RenderScene, origin, dirs, t, box, spec: CameraSpec) -> View:
    """The View of one camera from its rays' nearest hits (whichever ray
    caster found them): RGB shaded at the hit points, depth along the
    optical axis clipped to the range, the boxes' ids.

    Args:
      scene: one house; origin: float32[3]; dirs: float32[H*W, 3] world unit
        directions in pixel order; t: float32[H*W] distance to the hit (+inf
        none); box: int32[H*W] the box hit (-1 none); spec: static camera.
    """
    _, cos = camera_rays(spec)
    rgb, _ = shade(scene, origin, dirs, t, box)
    depth = jnp.clip(t * jnp.asarray(cos), spec.min_depth_m, spec.max_depth_m)
    hw = (spec.height, spec.width)
    semantic, instance, material, room = box_ids(scene, box)
    return View(
        rgb=(rgb.reshape(*hw, 3) * 255.0 + 0.5).astype(jnp.uint8),
        depth=depth.reshape(hw).astype(jnp.float32),
        semantic=semantic.reshape(hw).astype(jnp.int32),
        instance=instance.reshape(hw).astype(jnp.int32),
        material=material.reshape(hw).astype(jnp.int32),
        room=room.reshape(hw).astype(jnp.int32),
    )


def panorama_headings(offset_rad: jax.Array) -> jax.Array:
    """float32[12] heading of each panorama view: offset + k * 30 deg."""
    return offset_rad + jnp.arange(PANORAMA.num_views, dtype=jnp.float32) * math.radians(PANORAMA.view_deg)


def panorama_offsets() -> tuple[float, ...]:
    """The 12 views' headings relative to the agent's, the float32 values
    ``panorama_headings`` adds (for renderers that aim each view themselves)."""
    return tuple(float(h) for h in np.asarray(panorama_headings(jnp.float32(0.0))))


@functools.partial(jax.jit, static_argnames=("spec", "chunk", "candidates"))
def render_panorama(
    scene: RenderScene,
    xy: jax.Array,
    offset_rad: jax.Array,
    spec: CameraSpec = panorama_view_spec(),
    chunk: int = 64,
    candidates: int = 0,
) -> View:
    """The 12-view panorama from ``xy``: view k looks at ``offset + 30 deg * k``.

    With ``candidates``, the 12 views are cast as one view of 12 x w columns
    (each pinhole column has one horizontal direction, which is all
    ``cast_view`` asks), so their candidate rounds and any fallback are
    shared; the hits are the same as view by view.

    Returns:
      View with a leading view axis: rgb uint8[12, h, w, 3], depth, semantic,
      instance [12, h, w].
    """
    n, h, w = PANORAMA.num_views, spec.height, spec.width
    poses = jnp.concatenate([jnp.broadcast_to(xy, (n, 2)), panorama_headings(offset_rad)[:, None]], -1)
    origin, dirs = jax.vmap(lambda p: camera_frame(p, spec))(poses)  # [12, 3], [12, h*w, 3]
    origin = origin[0]
    if candidates:
        wide = dirs.reshape(n, h, w, 3).transpose(1, 0, 2, 3).reshape(h, n * w, 3)
        t, box, _ = cast_view(scene, origin, wide, candidates, chunk)
        t, box = (x.reshape(h, n, w).transpose(1, 0, 2).reshape(n, h * w) for x in (t, box))
    else:
        t, box = jax.vmap(lambda d: cast_rays(scene, origin, d, chunk))(dirs)
    return jax.vmap(lambda d, t, b: view_from_hits(scene, origin, d, t, b, spec))(dirs, t, box)
