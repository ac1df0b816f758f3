"""Node features theta = concat(phi, psi, mu), visual encoders and oracle
values. All jit + vmap-able. (The goal detector is :mod:`ovgjax.perception.detector`.)

**Visual encoder** (stands in for CLIP's image encoder): any
``encode(view, key) -> float32[D]`` is pluggable (:data:`ENCODERS` names the
embedded ones). The default, :func:`make_scene_encoder`, carries what a scene
encoder sees of a view, in the text embeddings' space (so that, as with
CLIP, an image and a phrase compare by cosine): the kind of room the view
looks into, the objects in it, and the surfaces, each part a unit vector
before they are weighted together (so walls, floors and ceilings, most of a
view's pixels, do not drown the objects), with an error model (scene
confusion, class dropout, noise; :class:`SceneEncoderSpec` gives the
defaults and why). :func:`make_area_encoder` is the earlier stand-in, the
pixel-area-weighted mean of the class and material embeddings: kept for
comparison (``ovgjax bench signal`` measures both). Both read the ray-cast
segmentation, which is the simulation's truth; their error models are what
keeps them from being cleaner than a learned encoder.

**Commonsense score** psi: cosine similarity between the goal's location
phrases and a placeholder's visual embedding -- aggregated (the weighted mean
phrase embedding, the paper's ``[N, 12]``; the default) or per phrase
(``[N, 12, K]``, as the reference code does). Unobserved placeholders score 0.

**Info feature** mu: node position (m, start frame), visited flag, goal text
embedding.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.config import GOAL_CATEGORIES, OBJECT_VALUE
from ovgjax.geometry import start_frame_to_world
from ovgjax.ovg.graph import OVG
from ovgjax.perception.commonsense import commonsense_table
from ovgjax.perception.text import TextTable, phrase
from ovgjax.scene.vocab import ROOM_TYPES, STRUCTURAL, vocab
from ovgjax.sim.render import View

Encoder = Callable[[View, jax.Array], jax.Array]


class SemanticEncoderTables(NamedTuple):
    """Device tables of the semantic encoder.

    Attributes:
      class_emb: float32[C, D] text embedding of each semantic class;
      material_emb: float32[M, D] of each material; structural: bool[C]
      classes shown by their material (walls, floors, ceilings).
    """

    class_emb: jax.Array
    material_emb: jax.Array
    structural: jax.Array


def semantic_tables(table: TextTable) -> SemanticEncoderTables:
    v = vocab()
    return SemanticEncoderTables(
        class_emb=jnp.asarray(table.rows([phrase(c) for c in v.classes])),
        material_emb=jnp.asarray(table.rows(list(v.materials))),
        structural=jnp.asarray([c in STRUCTURAL for c in v.classes]),
    )


def make_area_encoder(table: TextTable, noise_std: float = 0.0, class_dropout: float = 0.0) -> Encoder:
    """The pixel-area-weighted mean of the text embeddings of what a view
    shows (an object's class name, the material of walls, floors and
    ceilings), L2-normalised: the earlier stand-in (module doc).

    Args:
      table: text-embedding table; noise_std: expected norm of the Gaussian
        noise added to the unit embedding before renormalising (per-dimension
        std ``noise_std / sqrt(D)``); class_dropout: chance
        that each visible class is left out of the mean.
    """
    tabs = semantic_tables(table)
    n_cls = tabs.class_emb.shape[0]
    tokens_emb = jnp.concatenate([tabs.class_emb, tabs.material_emb])  # [C + M, D]

    def encode(view: View, key: jax.Array) -> jax.Array:
        sem = view.semantic.reshape(-1)
        mat = view.material.reshape(-1)
        hit = sem >= 0
        structural = tabs.structural[jnp.maximum(sem, 0)]
        token = jnp.where(structural, n_cls + jnp.maximum(mat, 0), jnp.maximum(sem, 0))
        area = jnp.zeros(tokens_emb.shape[0]).at[token].add(hit.astype(jnp.float32))
        k_drop, k_noise = jax.random.split(key)
        keep = jax.random.uniform(k_drop, area.shape) >= class_dropout
        area = area * keep
        mean = area @ tokens_emb / jnp.maximum(area.sum(), 1.0)
        return _noisy_unit(mean, noise_std, k_noise, area.sum() > 0)

    return encode


def _unit(x: jax.Array) -> jax.Array:
    return x / jnp.maximum(jnp.linalg.norm(x), 1e-9)


def _noisy_unit(x: jax.Array, noise_std: float, key: jax.Array, seen: jax.Array) -> jax.Array:
    """``x`` normalised, Gaussian noise of expected norm ``noise_std`` added,
    normalised again; 0 where nothing was ``seen``."""
    noisy = _unit(x) + noise_std / jnp.sqrt(x.shape[0]) * jax.random.normal(key, x.shape)
    return jnp.where(seen, _unit(noisy), 0.0)


@dataclass(frozen=True)
class SceneEncoderSpec:
    """The scene encoder's weights and error model (:func:`make_scene_encoder`).

    The rates are this project's estimates of a CLIP-like encoder on one 30
    degree view of a home, not measurements: zero-shot CLIP tells a few
    indoor scene kinds apart well on whole photographs but is far from
    perfect on a narrow crop, and what it recognises a room by is the things
    in it, so a view of bare walls and floor is recognised barely better
    than at chance.

    Attributes:
      room_weight, object_weight, surface_weight: weights of the three unit
        parts (the room the view looks into; the objects in it; the
        materials of its walls, floors and ceilings).
      scene_confusion: chance that a view showing objects is taken for a
        room of another type (drawn uniformly).
      bare_confusion: the same for a view that shows no object.
      class_dropout: chance that each visible object class is missed.
      min_object_px: pixels of a class that make it visible (1: a goal far
        away, a few pixels, is in the feature as fully as a near one; the
        dropout models the misses).
      noise_std: expected norm of the Gaussian noise added to the unit
        feature before renormalising.
    """

    room_weight: float = 1.0
    object_weight: float = 1.0
    surface_weight: float = 0.25
    scene_confusion: float = 0.2
    bare_confusion: float = 0.7
    class_dropout: float = 0.2
    min_object_px: int = 1
    noise_std: float = 0.3

    def __post_init__(self):
        rates = (self.scene_confusion, self.bare_confusion, self.class_dropout)
        if not all(0.0 <= r <= 1.0 for r in rates):
            raise ValueError(f"SceneEncoderSpec: confusion and dropout rates must lie in [0, 1], got {rates}")
        weights = (self.room_weight, self.object_weight, self.surface_weight, self.noise_std)
        if not all(w >= 0.0 for w in weights) or self.min_object_px < 1:
            raise ValueError(f"SceneEncoderSpec: weights and noise must be >= 0 and min_object_px >= 1, got {self}")


# Without the error model: what the parts carry when nothing is confused.
CLEAN_SCENE = SceneEncoderSpec(scene_confusion=0.0, bare_confusion=0.0, class_dropout=0.0, noise_std=0.0)


def make_scene_encoder(table: TextTable, spec: SceneEncoderSpec = SceneEncoderSpec()) -> Encoder:
    """The default visual encoder (module doc).

    feature = unit(noise + unit(room_weight * unit(sum_r share_r * e(r))
                                + object_weight * unit(sum_c seen_c * e(c))
                                + surface_weight * unit(sum_m area_m * e(m))))

    share_r is the share of the view's pixels in rooms of type r (the room it
    looks into, and the one beyond a door); with the confusion rate it is a
    random other type instead. seen_c is 1 for each object class with at
    least ``min_object_px`` pixels that survives the dropout. The surface part
    is the area-weighted mean of the materials of walls, floors and
    ceilings. e(.) are the text embeddings of the room type, class and
    material names. A view that hits nothing encodes to 0.
    """
    tabs = semantic_tables(table)
    rooms_emb = jnp.asarray(table.rows([phrase(r) for r in ROOM_TYPES]))  # [T, D]
    n_cls, n_room = tabs.class_emb.shape[0], rooms_emb.shape[0]

    def encode(view: View, key: jax.Array) -> jax.Array:
        sem = view.semantic.reshape(-1)
        hit = sem >= 0
        structural = tabs.structural[jnp.maximum(sem, 0)] & hit
        thing = hit & ~structural
        k_conf, k_other, k_drop, k_noise = jax.random.split(key, 4)
        # The objects: each visible class once, whatever its size.
        px = jnp.zeros(n_cls).at[jnp.maximum(sem, 0)].add(thing.astype(jnp.float32))
        seen = (px >= spec.min_object_px) & (jax.random.uniform(k_drop, (n_cls,)) >= spec.class_dropout)
        objects = _unit(seen.astype(jnp.float32) @ tabs.class_emb)
        # The surfaces: materials by area.
        mat = jnp.maximum(view.material.reshape(-1), 0)
        area = jnp.zeros(tabs.material_emb.shape[0]).at[mat].add(structural.astype(jnp.float32))
        surfaces = _unit(area @ tabs.material_emb)
        # The room: shares of the pixels by room type, or a confused guess.
        room = view.room.reshape(-1)
        share = jnp.zeros(n_room).at[jnp.maximum(room, 0)].add((hit & (room >= 0)).astype(jnp.float32))
        rate = jnp.where(px.sum() > 0, spec.scene_confusion, spec.bare_confusion)
        truth = jnp.argmax(share)
        other = (truth + 1 + jax.random.randint(k_other, (), 0, n_room - 1)) % n_room
        confused = jax.random.uniform(k_conf) < rate
        share = jnp.where(confused, jax.nn.one_hot(other, n_room), share)
        room_part = _unit(share @ rooms_emb)
        mix = spec.room_weight * room_part + spec.object_weight * objects + spec.surface_weight * surfaces
        return _noisy_unit(mix, spec.noise_std, k_noise, hit.any())

    return encode


ENCODERS = ("scene", "area-mean")


def make_encoder(table: TextTable, name: str = "scene") -> Encoder:
    """An embedded encoder by name (:data:`ENCODERS`): ``scene`` (the
    default, :func:`make_scene_encoder` with its error model) or
    ``area-mean`` (:func:`make_area_encoder`, without noise, as ovgjax used
    it before)."""
    if name == "scene":
        return make_scene_encoder(table)
    if name == "area-mean":
        return make_area_encoder(table)
    raise ValueError(f"unknown encoder {name!r}; choose from {', '.join(ENCODERS)}")


class GoalTables(NamedTuple):
    """Per goal category: text embedding float32[G, D]; location phrases
    float32[G, K, D] with weights float32[G, K] (0 for padding); the weighted
    mean phrase embedding float32[G, D] (unit)."""

    goal_emb: jax.Array
    phrase_emb: jax.Array
    phrase_w: jax.Array
    prior_emb: jax.Array


def goal_tables(table: TextTable, commonsense: dict | None = None) -> GoalTables:
    cs = commonsense or commonsense_table()
    k = max(len(v) for v in cs.values())
    d = table.dim
    emb = np.zeros((len(GOAL_CATEGORIES), k, d), np.float32)
    w = np.zeros((len(GOAL_CATEGORIES), k), np.float32)
    for g, cat in enumerate(GOAL_CATEGORIES):
        for j, (p, wt) in enumerate(cs[cat]):
            emb[g, j], w[g, j] = table[p], wt
    prior = (w[..., None] * emb).sum(1)
    prior /= np.maximum(np.linalg.norm(prior, axis=-1, keepdims=True), 1e-9)
    goal = table.rows([phrase(c) for c in GOAL_CATEGORIES])
    return GoalTables(jnp.asarray(goal), jnp.asarray(emb), jnp.asarray(w), jnp.asarray(prior))


def commonsense_score(ovg: OVG, goals: GoalTables, goal: jax.Array, per_phrase: bool = False) -> jax.Array:
    """psi: float32[N, P] (aggregated) or float32[N, P, K] (per phrase), in [-1, 1].

    Visual placeholders are unit vectors (or 0 when unobserved, giving 0).
    """
    feat = ovg.feat / jnp.maximum(jnp.linalg.norm(ovg.feat, axis=-1, keepdims=True), 1e-9)
    if per_phrase:
        psi = jnp.einsum("npd,kd->npk", feat, goals.phrase_emb[goal])
        return jnp.where(ovg.observed[..., None] & (goals.phrase_w[goal] > 0), psi, 0.0)
    psi = feat @ goals.prior_emb[goal]
    return jnp.where(ovg.observed, psi, 0.0)


# Columns of mu ahead of the goal embedding: position (x, y; start frame),
# visited flag, distance from the start and from the agent's node (m).
MU_GEOMETRY = 5


def geometry_columns(pos: jax.Array, visited: jax.Array, current: jax.Array) -> jax.Array:
    """float32[..., N, 5] = (x, y, visited, |pos|, |pos - pos[current]|) of
    node positions float32[..., N, 2] (start frame), visited bool[..., N] and
    the agent's node ``current`` int32[...]."""
    here = jnp.take_along_axis(pos, current[..., None, None].astype(jnp.int32), axis=-2)
    return jnp.concatenate(
        [
            pos,
            visited[..., None].astype(jnp.float32),
            jnp.linalg.norm(pos, axis=-1, keepdims=True),
            jnp.linalg.norm(pos - here, axis=-1, keepdims=True),
        ],
        -1,
    )


def info_feature(ovg: OVG, goals: GoalTables, goal: jax.Array) -> jax.Array:
    """mu: float32[N, 5 + D] = (x, y, visited, distance from the start,
    distance from the agent's node, goal embedding): the paper's (position,
    visited, goal) and the two distances, which do not depend on the start's
    heading (OVGNet's ``positions`` picks which it reads)."""
    n = ovg.pos.shape[0]
    g = jnp.broadcast_to(goals.goal_emb[goal], (n, goals.goal_emb.shape[1]))
    return jnp.concatenate([geometry_columns(ovg.pos, ovg.visited, ovg.current), g], -1)


def node_features(ovg: OVG, goals: GoalTables, goal: jax.Array, per_phrase: bool = False) -> jax.Array:
    """theta: float32[N, P*D + P(*K) + 5 + D], zero on padding nodes."""
    n = ovg.pos.shape[0]
    phi = ovg.feat.reshape(n, -1)
    psi = commonsense_score(ovg, goals, goal, per_phrase).reshape(n, -1)
    theta = jnp.concatenate([phi, psi, info_feature(ovg, goals, goal)], -1)
    return jnp.where(ovg.valid[:, None], theta, 0.0)


def object_value_labels(
    ovg: OVG,
    field: jax.Array,
    origin_xy: tuple[float, float],
    cell_size_m: float,
    start_pose: jax.Array,
    d_max_m: float = OBJECT_VALUE.d_max_m,
    snap_m: float = OBJECT_VALUE.snap_m,
) -> tuple[jax.Array, jax.Array]:
    """Oracle object values v(n) = max(1 - d_geo / d_max, 0), float32[N], and
    known bool[N]: the value was read from the field.

    d_geo is read at the navigable cell nearest to the node within ``snap_m``
    (Chebyshev; of equally near cells, the smallest d_geo): a visited node can sit on a cell that rasterisation marked
    blocked (the base touches a wall) and a placeholder 1 m out can fall on
    furniture; their geodesic distance is that of the free space beside them,
    not "unreachable".

    Args:
      field: float32[H, W] geodesic distance to the goal's success region
        (+inf where blocked or unreachable).
      origin_xy, cell_size_m: the field's grid transform (static).
      start_pose: float32[3] world pose of the start frame (node positions are
        relative to it).

    Padding nodes, nodes off the grid and nodes with no reachable cell within
    ``snap_m`` get 0, and ``known`` False: their 0 is a fallback, not a
    measured value (training leaves them out by default).
    """
    world = start_frame_to_world(ovg.pos, start_pose)
    u = (world[:, 0] - origin_xy[0]) / cell_size_m  # continuous column
    w_ = (world[:, 1] - origin_xy[1]) / cell_size_m  # continuous row
    col, row = jnp.floor(u).astype(jnp.int32), jnp.floor(w_).astype(jnp.int32)
    h, w = field.shape
    k = int(round(snap_m / cell_size_m))
    offs = jnp.arange(-k, k + 1)
    rr = row[:, None, None] + offs[None, :, None]  # [N, 2k+1, 1]
    cc = col[:, None, None] + offs[None, None, :]  # [N, 1, 2k+1]
    inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
    d = jnp.where(inside, field[jnp.clip(rr, 0, h - 1), jnp.clip(cc, 0, w - 1)], jnp.inf)
    # Squared distance from the node to each cell's centre; only finite cells count.
    gap = (rr + 0.5 - w_[:, None, None]) ** 2 + (cc + 0.5 - u[:, None, None]) ** 2
    gap = jnp.where(jnp.isfinite(d), gap, jnp.inf)
    closest = gap == jnp.min(gap, axis=(1, 2), keepdims=True)
    nearest = jnp.min(jnp.where(closest, d, jnp.inf), axis=(1, 2))  # ties: the smaller distance
    v = jnp.maximum(1.0 - nearest / d_max_m, 0.0)
    known = ovg.valid & jnp.isfinite(nearest)
    return jnp.where(known, v, 0.0), known
