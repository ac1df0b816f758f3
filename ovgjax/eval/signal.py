"""The direction-ranking probe: what each cue says about where the goal is.

For random (pose, goal) pairs in a split's houses, the 12 panorama views from
the pose are scored by the true object value a short way out in their
direction, and each cue alone ranks the directions:

    value(k) = max over d in ``ProbeSpec.distances_m``, d <= free(k), of
               max(1 - d_geo(point at d along heading k) / d_max, 0)

free(k) being how far the agent's centre can go straight along heading k
(navigable cells, marched cell by cell); a direction free for less than
``min_free_m`` is no direction (as a candidate node is not added there).
The cues, each float32[12] per pair, higher is chosen:

    psi            cos(view feature, the goal's prior embedding) (the
                   aggregated commonsense score, the paper's [N, 12])
    psi-max        the largest per-place cosine (the per-phrase form, [N, 12, K])
    goal-cos       cos(view feature, the goal's own text embedding)
    goal-pixels    pixels of the goal's class in the view (what a detector
                   sees; 0 in most views, ties broken at random)
    open           free(k), a feature-free rule (the most open direction)
    model          OVGNet's value of a candidate 1 m out in that direction,
                   on the graph of a first decision (the visited node with
                   its panorama, one candidate per free direction)
    random         a uniform pick

Per pair: NRS = 1 - (rank(k*) - 1) / |K| (k* the cue's top direction, rank its
rank by value among the |K| free directions, ties counted in its favour; a
tie at the cue's top is the mean over the tied directions), and Spearman's
rank correlation of cue and value over the free directions (pairs where
either is constant are left out). Intervals resample the houses (a cluster
bootstrap), since pairs in one house are not independent.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.config import OBJECT_VALUE
from ovgjax.model import ovgnet
from ovgjax.model.ovgnet import OVGNetConfig
from ovgjax.nav.values import graph_batch
from ovgjax.ovg import graph
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.features import Encoder, GoalTables
from ovgjax.scene.arrays import scene_arrays
from ovgjax.scene.episodes import PreparedHouse
from ovgjax.scene.vocab import ROOM_TYPES
from ovgjax.sim.render import CameraSpec, View, panorama_headings, render_panorama, render_scene

CUES = ("psi", "psi-max", "goal-cos", "goal-pixels", "open", "model", "random")


@dataclass(frozen=True)
class ProbeSpec:
    """The probe's geometry.

    Attributes:
      distances_m: where along a direction its value is read; min_free_m: a
      direction must be free this far to count; min_goal_m: pairs whose pose
      is closer than this (geodesic) to the goal's success region are not
      drawn (the goal is found there, not searched for).
    """

    distances_m: tuple[float, ...] = (1.0, 1.5, 2.0, 2.5, 3.0)
    min_free_m: float = 1.0
    min_goal_m: float = 1.0

    def __post_init__(self):
        if not self.distances_m or min(self.distances_m) <= 0 or self.min_free_m <= 0:
            raise ValueError(f"ProbeSpec: distances and min_free_m must be > 0, got {self}")


def view_headings() -> np.ndarray:
    """float32[12] heading of panorama view k relative to the agent's: k * 30 deg
    (the float32 values ``panorama_headings`` gives, computed on the host so
    that traced code may call it)."""
    with jax.ensure_compile_time_eval():
        return np.asarray(panorama_headings(jnp.float32(0.0)), np.float32)


def sample_pairs(prep: PreparedHouse, n: int, rng: np.random.Generator, spec: ProbeSpec = ProbeSpec()) -> np.ndarray:
    """float32[n', 4] (x m, y m, heading rad, goal category) of up to ``n``
    random pairs in one house: a navigable cell, a goal category present in
    the house and reachable from it at least ``spec.min_goal_m`` away, a
    uniform heading. Fewer (none) where the house has no such cell."""
    cats = prep.fields.categories
    if cats.size == 0:
        return np.zeros((0, 4), np.float32)
    dist = prep.fields.dist  # [C, H, W]
    ok = np.isfinite(dist) & (dist >= spec.min_goal_m) & prep.grids.navigable[None]
    cells = np.argwhere(ok.any(0))
    if cells.size == 0:
        return np.zeros((0, 4), np.float32)
    pick = cells[rng.integers(0, len(cells), n)]
    goals = np.empty(n, np.int64)
    for i, (r, c) in enumerate(pick):
        goals[i] = cats[rng.choice(np.flatnonzero(ok[:, r, c]))]
    xy = prep.grids.transform.cell_to_world(pick)
    heading = rng.uniform(-math.pi, math.pi, n)
    return np.concatenate([xy, heading[:, None], goals[:, None]], 1).astype(np.float32)


class DirectionValues(NamedTuple):
    """Per pair and direction: value float32[P, 12] (0 where not free),
    free_m float32[P, 12], valid bool[P, 12] (free for ``min_free_m``)."""

    value: np.ndarray
    free_m: np.ndarray
    valid: np.ndarray


def direction_values(prep: PreparedHouse, pairs: np.ndarray, spec: ProbeSpec = ProbeSpec()) -> DirectionValues:
    """The true value of each panorama direction of each pair (module doc)."""
    t = prep.grids.transform
    reach = max(spec.distances_m)
    steps = np.arange(1, int(math.ceil(reach / t.cell_size_m)) + 1) * t.cell_size_m  # [S]
    ang = pairs[:, 2:3] + view_headings()[None, :]  # [P, V]
    dirs = np.stack([np.cos(ang), np.sin(ang)], -1)  # [P, V, 2]
    pts = pairs[:, None, None, :2] + steps[None, None, :, None] * dirs[:, :, None, :]  # [P, V, S, 2]
    cells = t.world_to_cell(pts)
    inside = t.contains(cells)
    rc = np.where(inside[..., None], cells, 0)
    nav = prep.grids.navigable[rc[..., 0], rc[..., 1]] & inside
    blocked = ~nav
    first = np.where(blocked.any(-1), blocked.argmax(-1), len(steps))  # steps that are free
    free_m = np.where(first > 0, steps[np.maximum(first - 1, 0)], 0.0)
    free_m = np.where(first == len(steps), steps[-1], free_m).astype(np.float32)
    cats = prep.fields.categories
    slot = np.searchsorted(cats, pairs[:, 3].astype(np.int64))
    value = np.zeros(ang.shape, np.float32)
    for d in spec.distances_m:
        j = int(round(d / t.cell_size_m)) - 1
        c = rc[:, :, j]
        field = prep.fields.dist[slot[:, None], c[..., 0], c[..., 1]]
        v = np.maximum(1.0 - field / OBJECT_VALUE.d_max_m, 0.0)
        reached = free_m >= d - 1e-6
        value = np.where(reached & np.isfinite(field), np.maximum(value, v), value)
    valid = free_m >= spec.min_free_m - 1e-6
    return DirectionValues(np.where(valid, value, 0.0).astype(np.float32), free_m, valid)


def render_pairs(prep: PreparedHouse, pairs: np.ndarray, view_spec: CameraSpec, max_boxes: int, candidates: int):
    """The 12-view panorama at every pair's pose: View [P, 12, h, w]."""
    scene = render_scene(scene_arrays(prep.house, max_boxes))
    return _panoramas(scene, jnp.asarray(pairs[:, :2]), jnp.asarray(pairs[:, 2]), view_spec, candidates)


@functools.partial(jax.jit, static_argnames=("view_spec", "candidates"))
def _panoramas(scene, xy, heading, view_spec, candidates):
    return jax.vmap(lambda p, h: render_panorama(scene, p, h, view_spec, candidates=candidates))(xy, heading)


def encode_views(encoder: Encoder, views: View, key: jax.Array) -> jax.Array:
    """float32[P, 12, D] features of every view (a key per view)."""
    p, v = views.depth.shape[:2]
    keys = jax.random.split(key, p * v).reshape(p, v)
    return jax.jit(jax.vmap(jax.vmap(encoder)))(views, keys)


def feature_cues(feats: jax.Array, views: View, goal: jax.Array, goals: GoalTables) -> dict[str, jax.Array]:
    """The cues read from the views alone, float32[P, 12] each (module doc)."""
    unit = feats / jnp.maximum(jnp.linalg.norm(feats, axis=-1, keepdims=True), 1e-9)
    seen = jnp.linalg.norm(feats, axis=-1) > 0
    psi = jnp.einsum("pvd,pd->pv", unit, goals.prior_emb[goal])
    per = jnp.einsum("pvd,pkd->pvk", unit, goals.phrase_emb[goal])
    per = jnp.where(goals.phrase_w[goal][:, None, :] > 0, per, -jnp.inf).max(-1)
    goal_cos = jnp.einsum("pvd,pd->pv", unit, goals.goal_emb[goal])
    pixels = (views.semantic == goal[:, None, None, None]).sum((-1, -2)).astype(jnp.float32)
    return {
        "psi": jnp.where(seen, psi, 0.0),
        "psi-max": jnp.where(seen, per, 0.0),
        "goal-cos": jnp.where(seen, goal_cos, 0.0),
        "goal-pixels": pixels,
    }


def first_decision_graph(feats: jax.Array, valid: jax.Array, spec: OVGSpec) -> graph.OVG:
    """The OVG of a first decision (one pair): the start node visited with
    its panorama ``feats`` float32[12, D], and a candidate ``edge_length_m``
    out in every ``valid`` bool[12] direction, joined to it and holding the
    view that looks at it (as the agent's expansion would leave them)."""
    headings = jnp.asarray(view_headings())
    feats, valid = jnp.asarray(feats), jnp.asarray(valid)
    ovg = graph.observe_visited(graph.init(spec), jnp.int32(0), feats, headings, jnp.int32(0))

    def add(k, carry):
        ovg, nodes = carry
        point = spec.edge_length_m * jnp.stack([jnp.cos(headings[k]), jnp.sin(headings[k])])
        grown, i = graph.add_node(ovg, point, spec.merge_radius_m, jnp.int32(0))
        grown = graph.connect(grown, jnp.int32(0), i, jnp.int32(0))
        keep = valid[k]
        ovg = jax.tree_util.tree_map(lambda a, b: jnp.where(keep, a, b), grown, ovg)
        return ovg, nodes.at[k].set(jnp.where(keep, i, -1))

    ovg, nodes = jax.lax.fori_loop(0, headings.shape[0], add, (ovg, jnp.full(headings.shape[0], -1, jnp.int32)))
    return graph.observe_candidates(ovg, nodes, feats, headings, jnp.int32(0)), nodes


def model_cue(
    params: dict, cfg: OVGNetConfig, goals: GoalTables, feats: jax.Array, valid: jax.Array, goal: jax.Array
) -> jax.Array:
    """float32[P, 12]: OVGNet's value of each direction's candidate on the
    first-decision graph (:func:`first_decision_graph`); 0 where not free."""
    spec = OVGSpec(max_nodes=16, feat_dim=feats.shape[-1])

    def one(f, ok, g):
        ovg, nodes = first_decision_graph(f, ok, spec)
        v = ovgnet.apply(params, graph_batch(ovg, goals, g), cfg)[0]
        return jnp.where(nodes >= 0, v[jnp.maximum(nodes, 0)], 0.0)

    return jax.jit(jax.vmap(one))(feats, valid, goal)


def pair_nrs(score: np.ndarray, value: np.ndarray, valid: np.ndarray) -> float:
    """One pair's NRS of ``score`` float[12] (module doc); nan without a free direction."""
    n = int(valid.sum())
    if n == 0:
        return float("nan")
    s, v = score[valid], value[valid]
    top = np.flatnonzero(s >= s.max() - 1e-7)
    return float(np.mean([1.0 - np.sum(v > v[k]) / n for k in top]))


def random_pair_nrs(value: np.ndarray, valid: np.ndarray) -> float:
    """The expected NRS of a uniform pick among the free directions."""
    return pair_nrs(np.zeros_like(value), value, valid)


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    xs = x[order]
    i = 0
    while i < len(x):
        j = i
        while j + 1 < len(x) and xs[j + 1] == xs[i]:
            j += 1
        ranks[order[i : j + 1]] = 0.5 * (i + j)
        i = j + 1
    return ranks


def pair_spearman(score: np.ndarray, value: np.ndarray, valid: np.ndarray) -> float:
    """Spearman's rank correlation over the free directions (average ranks
    for ties); nan where fewer than 3 are free or either side is constant."""
    s, v = score[valid], value[valid]
    if len(s) < 3 or np.ptp(s) == 0 or np.ptp(v) == 0:
        return float("nan")
    rs, rv = _ranks(s), _ranks(v)
    rs, rv = rs - rs.mean(), rv - rv.mean()
    return float((rs * rv).sum() / np.sqrt((rs**2).sum() * (rv**2).sum()))


def cluster_ci(x: np.ndarray, cluster: np.ndarray, resamples: int = 2000, seed: int = 0, level: float = 0.95):
    """(mean, lower, upper) of the mean of ``x`` float[n] (nan left out),
    the interval from resampling the clusters (houses) with replacement."""
    x = np.asarray(x, np.float64)
    keep = np.isfinite(x)
    x, cluster = x[keep], np.asarray(cluster)[keep]
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    ids = np.unique(cluster)
    sums = np.array([x[cluster == c].sum() for c in ids])
    counts = np.array([(cluster == c).sum() for c in ids], np.float64)
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(ids), (resamples, len(ids)))
    means = sums[pick].sum(1) / np.maximum(counts[pick].sum(1), 1)
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(means, [tail, 100 - tail])
    return float(x.mean()), float(lo), float(hi)


def view_room(views: View) -> np.ndarray:
    """int[...]: the room type most of a view's pixels belong to (-1: none), over the views' leading axes."""
    room = np.asarray(views.room)
    flat = room.reshape(*room.shape[:-2], -1)
    counts = np.stack([(flat == r).sum(-1) for r in range(len(ROOM_TYPES))], -1)
    return np.where(counts.sum(-1) > 0, counts.argmax(-1), -1)


def linear_room_probe(
    train_x: np.ndarray, train_y: np.ndarray, test_x: np.ndarray, test_y: np.ndarray, ridge: float = 1e-2
) -> dict[str, float]:
    """Ridge regression from features to one-hot room types, fitted on the
    training views and scored on the test views by arg max: accuracy beside
    the most frequent training type's (the baseline) and chance."""
    n_types = len(ROOM_TYPES)
    fit = train_y >= 0
    x, y = np.asarray(train_x, np.float64)[fit], train_y[fit]
    xb = np.concatenate([x, np.ones((len(x), 1))], 1)
    onehot = np.eye(n_types)[y]
    w = np.linalg.solve(xb.T @ xb + ridge * len(x) * np.eye(xb.shape[1]), xb.T @ onehot)
    test = test_y >= 0
    tx = np.concatenate([np.asarray(test_x, np.float64)[test], np.ones((int(test.sum()), 1))], 1)
    pred = (tx @ w).argmax(1)
    majority = np.bincount(y, minlength=n_types).argmax()
    return {
        "accuracy": float((pred == test_y[test]).mean()),
        "majority": float((test_y[test] == majority).mean()),
        "chance": 1.0 / n_types,
        "train_views": int(fit.sum()),
        "test_views": int(test.sum()),
    }


def prior_agreement(places: dict[str, list[tuple[str, float]]], shares: np.ndarray) -> list[dict]:
    """Per goal category: the commonsense prior's room-type distribution
    beside the houses' (``ovgjax.scene.house.room_shares``, float[G, T]),
    the prior's first room type, whether it is among the houses' two most
    frequent (``agrees``; False for a category whose prior names no room
    type), and Spearman's rank correlation of the two over the room types
    (nan where either is constant)."""
    from ovgjax.config import GOAL_CATEGORIES
    from ovgjax.perception.commonsense import room_distribution

    out = []
    for g, cat in enumerate(GOAL_CATEGORIES):
        dist = room_distribution(places[cat])
        prior = np.array([dist.get(r, 0.0) for r in ROOM_TYPES])
        first = next((p.replace(" ", "_") for p, _ in places[cat] if p.replace(" ", "_") in ROOM_TYPES), None)
        top2 = [ROOM_TYPES[i] for i in np.argsort(-shares[g], kind="stable")[:2] if shares[g, i] > 0]
        out.append(
            {
                "goal": cat,
                "prior": {r: float(w) for r, w in zip(ROOM_TYPES, prior) if w > 0},
                "houses": {r: float(w) for r, w in zip(ROOM_TYPES, shares[g]) if w > 0},
                "first": first,
                "houses_top2": top2,
                "agrees": first is not None and first in top2,
                "spearman": pair_spearman(prior, shares[g], np.ones(len(ROOM_TYPES), bool)),
            }
        )
    return out


__all__ = [
    "CUES",
    "DirectionValues",
    "ProbeSpec",
    "cluster_ci",
    "direction_values",
    "encode_views",
    "feature_cues",
    "first_decision_graph",
    "linear_room_probe",
    "model_cue",
    "pair_nrs",
    "pair_spearman",
    "prior_agreement",
    "random_pair_nrs",
    "render_pairs",
    "sample_pairs",
    "view_headings",
    "view_room",
]
