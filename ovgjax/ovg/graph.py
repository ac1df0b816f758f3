"""The padded Object Value Graph and its pure functions (jit + vmap).

Nodes are places in the *estimated* frame of the episode's start (x, y in
metres, headings in radians from the start heading). Node 0 is the start. A
node is *visited* once the agent has stood on it; the others are candidates.
Each node has ``num_placeholders`` (12) visual placeholders, one per 30 deg
of global heading: placeholder k holds the view looking at heading 30 deg * k.

Every function takes and returns an :class:`OVG` of fixed shape. Adding a
node when all ``max_nodes`` are in use changes nothing but the ``overflow``
counter, so overflow is counted, never silent. The ``*_time`` fields record
the step at which each node, edge and placeholder value appeared. Nodes and
edges never change once added, but a placeholder can be rewritten (a
candidate seen from a second node, a node visited or revisited): with
``OVGSpec.history`` > 0 the value a write replaces is kept in a log of
superseded values (``hist_*``), so that a trajectory's final OVG describes
every earlier snapshot exactly (``ovgjax.dataset.snapshot_batch``). A log
that is full counts what it could not keep (``hist_lost``) and the step of
its first loss (``hist_lost_at``): snapshots from then on are not exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.config import PANORAMA
from ovgjax.ovg.local_map import LocalMap, LocalMapSpec, segment_clear


@dataclass(frozen=True)
class OVGSpec:
    """Static shape and geometry of an OVG; the defaults are the paper's.

    Attributes:
      max_nodes: N, the static padding size of one OVG; feat_dim: D of a
        visual feature; num_placeholders: P, orientation placeholders per
        node (one per 30 deg).
      edge_length_m: distance l of a new candidate from the current node;
        candidate_headings_deg: candidate directions relative to the view;
        merge_radius_m: nodes closer than this are merged.
      link_tolerance_deg: angular window of the panoramic navigability check.
      panorama_candidates: also add candidates in every navigable panorama
        direction (:func:`expand_panorama`), not only ahead.
      history: records of superseded placeholder values kept (0 = none, as
        an agent needs; data collection keeps them, module doc).
    """

    max_nodes: int = 128
    feat_dim: int = 384
    num_placeholders: int = 12
    edge_length_m: float = 1.0
    candidate_headings_deg: tuple[float, ...] = (-30.0, 0.0, 30.0)
    merge_radius_m: float = 0.5
    link_tolerance_deg: float = 0.5 * PANORAMA.view_deg
    panorama_candidates: bool = False
    history: int = 0


class OVG(NamedTuple):
    """One padded OVG (N = max_nodes, P = placeholders, D = feature size).

    Attributes:
      pos: float32[N, 2] node positions (m, start frame); 0 for padding.
      valid: bool[N] real nodes; visited: bool[N] nodes the agent stood on.
      feat: float32[N, P, D] visual placeholders (0 where unobserved).
      observed: bool[N, P] placeholders holding a view.
      edges: float32[N, N] symmetric edge lengths (m); 0 = no edge.
      node_time, obs_time: int32[N], int32[N, P] step a node appeared / a
        placeholder last changed (-1 never); edge_time: int32[N, N] (-1 none);
        visit_time: int32[N] step the node was first visited (-1 never).
      current: int32[] node the agent is at; count: int32[] nodes in use;
      overflow: int32[] nodes that could not be added (full graph).
      hist_feat: float32[L, D] superseded placeholder values (L = history);
      hist_slot: int32[L] their placeholder, node * P + k (-1 unused);
      hist_from, hist_until: int32[L] the step the value was written and the
        step it was replaced (it was live for hist_from <= t < hist_until);
      hist_count: int32[] records in use; hist_lost: int32[] records that
        did not fit; hist_lost_at: int32[] step of the first loss (-1 none).
    """

    pos: jax.Array
    valid: jax.Array
    visited: jax.Array
    feat: jax.Array
    observed: jax.Array
    edges: jax.Array
    node_time: jax.Array
    obs_time: jax.Array
    edge_time: jax.Array
    visit_time: jax.Array
    current: jax.Array
    count: jax.Array
    overflow: jax.Array
    hist_feat: jax.Array
    hist_slot: jax.Array
    hist_from: jax.Array
    hist_until: jax.Array
    hist_count: jax.Array
    hist_lost: jax.Array
    hist_lost_at: jax.Array


def init(spec: OVGSpec, start_xy: jax.Array | None = None) -> OVG:
    """An OVG holding the start node (visited, current)."""
    n, p, d, h = spec.max_nodes, spec.num_placeholders, spec.feat_dim, spec.history
    start = jnp.zeros(2, jnp.float32) if start_xy is None else jnp.asarray(start_xy, jnp.float32)
    first = jnp.arange(n) == 0
    return OVG(
        pos=jnp.zeros((n, 2), jnp.float32).at[0].set(start),
        valid=first,
        visited=first,
        feat=jnp.zeros((n, p, d), jnp.float32),
        observed=jnp.zeros((n, p), bool),
        edges=jnp.zeros((n, n), jnp.float32),
        node_time=jnp.where(first, 0, -1).astype(jnp.int32),
        obs_time=jnp.full((n, p), -1, jnp.int32),
        edge_time=jnp.full((n, n), -1, jnp.int32),
        visit_time=jnp.where(first, 0, -1).astype(jnp.int32),
        current=jnp.int32(0),
        count=jnp.int32(1),
        overflow=jnp.int32(0),
        hist_feat=jnp.zeros((h, d), jnp.float32),
        hist_slot=jnp.full(h, -1, jnp.int32),
        hist_from=jnp.full(h, -1, jnp.int32),
        hist_until=jnp.full(h, -1, jnp.int32),
        hist_count=jnp.int32(0),
        hist_lost=jnp.int32(0),
        hist_lost_at=jnp.int32(-1),
    )


def write_placeholders(ovg: OVG, node: jax.Array, upd: jax.Array, feat: jax.Array, t: jax.Array) -> OVG:
    """Write ``feat`` float32[P, D] into node ``node``'s placeholders ``upd``
    bool[P] at step t (nothing where ``node`` is not a node index).

    A write that leaves a value as it was changes nothing (not even its
    time). A value replaced that was written before step t goes to the
    history log when the OVG keeps one; a value written and replaced within
    step t was never seen at a decision and is not kept. Every write touches
    one node, so only that node's row is read and written (a whole-graph
    [N, P, D] select per write was most of an OVG update's time).
    """
    n = ovg.observed.shape[0]
    i = jnp.clip(node, 0, n - 1)
    upd = upd & (node >= 0) & (node < n)
    observed, old_feat, obs_time = ovg.observed[i], ovg.feat[i], ovg.obs_time[i]
    same = observed & jnp.all(feat == old_feat, axis=-1)
    changed = upd & ~same
    ovg = _keep_superseded(ovg, i, changed & observed & (obs_time < t), t)
    return ovg._replace(
        feat=ovg.feat.at[i].set(jnp.where(changed[:, None], feat, old_feat)),
        observed=ovg.observed.at[i].set(observed | upd),
        obs_time=ovg.obs_time.at[i].set(jnp.where(changed, t, obs_time)),
    )


def _keep_superseded(ovg: OVG, node: jax.Array, old: jax.Array, t: jax.Array) -> OVG:
    """Append node ``node``'s placeholders ``old`` bool[P] (their current
    values) to the log, in slot order."""
    cap = ovg.hist_slot.shape[0]
    if cap == 0:  # static: no log
        return ovg
    p = old.shape[0]
    pos = ovg.hist_count + jnp.cumsum(old) - 1
    dest = jnp.where(old & (pos < cap), pos, cap)  # cap is out of range: dropped
    put = lambda buf, x: buf.at[dest].set(x, mode="drop")
    pushed = old.sum().astype(jnp.int32)
    kept = jnp.minimum(pushed, jnp.maximum(cap - ovg.hist_count, 0))
    lost = pushed - kept
    return ovg._replace(
        hist_feat=put(ovg.hist_feat, ovg.feat[node]),
        hist_slot=put(ovg.hist_slot, node * p + jnp.arange(p, dtype=jnp.int32)),
        hist_from=put(ovg.hist_from, ovg.obs_time[node]),
        hist_until=put(ovg.hist_until, jnp.full(p, t, jnp.int32)),
        hist_count=ovg.hist_count + kept,
        hist_lost=ovg.hist_lost + lost,
        hist_lost_at=jnp.where((lost > 0) & (ovg.hist_lost_at < 0), t, ovg.hist_lost_at).astype(jnp.int32),
    )


def placeholder_index(heading_rad: jax.Array, num_placeholders: int = OVGSpec.num_placeholders) -> jax.Array:
    """int32[...]: the placeholder of a global heading (nearest multiple of 360/P deg)."""
    step = 2.0 * math.pi / num_placeholders
    return (jnp.round(heading_rad / step).astype(jnp.int32)) % num_placeholders


def nearest_node(ovg: OVG, xy: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(index int32[], distance float32[]) of the valid node nearest to xy."""
    d = jnp.where(ovg.valid, jnp.linalg.norm(ovg.pos - xy, axis=-1), jnp.inf)
    i = jnp.argmin(d).astype(jnp.int32)
    return i, d[i]


def add_node(
    ovg: OVG, xy: jax.Array, merge_radius_m: float, t: jax.Array, prefer: jax.Array | int = -1
) -> tuple[OVG, jax.Array]:
    """Add a candidate at ``xy``, or reuse the node within ``merge_radius_m``.

    Args:
      prefer: int32[] a node to reuse, where it is valid and within
        ``merge_radius_m``, even if another node is nearer (-1: the nearest);
        an agent that has reached its subgoal arrives at that node.

    Returns:
      (ovg, index int32[]); index -1 when the graph was full (``overflow`` + 1).
    """
    near, dist = nearest_node(ovg, xy)
    p = jnp.maximum(prefer, 0)
    take = (prefer >= 0) & ovg.valid[p] & (jnp.linalg.norm(ovg.pos[p] - xy) < merge_radius_m)
    near, dist = jnp.where(take, p, near).astype(jnp.int32), jnp.where(take, 0.0, dist)
    merge = dist < merge_radius_m
    n = ovg.pos.shape[0]
    room = ovg.count < n
    new = jnp.where(room, ovg.count, -1)
    adding = ~merge & room
    slot = jnp.arange(n) == new
    put = slot & adding
    ovg = ovg._replace(
        pos=jnp.where(put[:, None], xy[None, :], ovg.pos),
        valid=ovg.valid | put,
        node_time=jnp.where(put, t, ovg.node_time),
        count=ovg.count + adding.astype(jnp.int32),
        overflow=ovg.overflow + (~merge & ~room).astype(jnp.int32),
    )
    return ovg, jnp.where(merge, near, new).astype(jnp.int32)


def connect(ovg: OVG, a: jax.Array, b: jax.Array, t: jax.Array) -> OVG:
    """Join nodes a and b with an edge of their Euclidean length (no-op if either
    is -1, a == b, or the edge exists)."""
    n = ovg.pos.shape[0]
    ok = (a >= 0) & (b >= 0) & (a != b)
    ai, bi = jnp.maximum(a, 0), jnp.maximum(b, 0)
    length = jnp.maximum(jnp.linalg.norm(ovg.pos[ai] - ovg.pos[bi]), 1e-3)
    fresh = ok & (ovg.edges[ai, bi] == 0)
    rows = jnp.arange(n)
    mask = ((rows[:, None] == ai) & (rows[None, :] == bi)) | ((rows[:, None] == bi) & (rows[None, :] == ai))
    mask = mask & fresh
    return ovg._replace(edges=jnp.where(mask, length, ovg.edges), edge_time=jnp.where(mask, t, ovg.edge_time))


def candidate_points(spec: OVGSpec, xy: jax.Array, heading_rad: jax.Array) -> jax.Array:
    """float32[K, 2]: the candidate positions (start frame) around the agent."""
    offs = jnp.radians(jnp.asarray(spec.candidate_headings_deg, jnp.float32))
    ang = heading_rad + offs
    return xy[None, :] + spec.edge_length_m * jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)


def expand(
    ovg: OVG, spec: OVGSpec, lmap: LocalMap, map_spec: LocalMapSpec, heading_rad: jax.Array, t: jax.Array
) -> tuple[OVG, jax.Array]:
    """Add the candidates around the current node that the local map shows free.

    A candidate at heading ``heading + offset`` and distance ``edge_length_m``
    is kept when the straight path to it is free of (inflated) obstacles in the
    egocentric local map; it is merged with an existing node within
    ``merge_radius_m`` and joined to the current node.

    Args:
      lmap: local map taken at the current node facing ``heading_rad``.

    Returns:
      (ovg, added int32[K]): node index of each candidate, -1 if not free or
      not added.
    """
    here = ovg.pos[ovg.current]
    offs = jnp.radians(jnp.asarray(spec.candidate_headings_deg, jnp.float32))
    local = spec.edge_length_m * jnp.stack([jnp.cos(offs), jnp.sin(offs)], -1)  # agent frame
    points = candidate_points(spec, here, heading_rad)
    k = len(spec.candidate_headings_deg)

    def one(j, carry):  # one loop body in the program, the headings in order
        ovg, idx = carry
        free = segment_clear(lmap, local[j], map_spec)
        grown, i = add_node(ovg, points[j], spec.merge_radius_m, t)
        i = jnp.where(free, i, -1)
        grown = connect(grown, ovg.current, i, t)
        ovg = jax.tree_util.tree_map(lambda a, b: jnp.where(free, a, b), grown, ovg)
        return ovg, idx.at[j].set(i)

    return jax.lax.fori_loop(0, k, one, (ovg, jnp.full(k, -1, jnp.int32)))


def observe_visited(ovg: OVG, node: jax.Array, view_feats: jax.Array, view_headings: jax.Array, t: jax.Array) -> OVG:
    """Fill a visited node's placeholders from its panorama.

    Args:
      node: int32[] node; view_feats: float32[V, D] encoded panorama views;
      view_headings: float32[V] global heading of each view (radians).
    """
    p = ovg.observed.shape[1]
    k = placeholder_index(view_headings, p)
    hit = jax.nn.one_hot(k, p, dtype=jnp.float32)  # [V, P]
    counts = hit.sum(0)
    pooled = (hit.T @ view_feats) / jnp.maximum(counts, 1.0)[:, None]  # views sharing a slot average
    return write_placeholders(ovg, node, counts > 0, pooled, t)


def observe_candidates(
    ovg: OVG, nodes: jax.Array, view_feats: jax.Array, view_headings: jax.Array, t: jax.Array
) -> OVG:
    """Give each candidate the view that looks at it from the current node.

    For every node in ``nodes`` (int32[K], -1 skipped) that is not visited, the
    panorama view whose heading is nearest the direction current -> node is
    written into the placeholder of that global heading (later observations
    from other nodes fill or update other placeholders).
    """
    here = ovg.pos[ovg.current]
    p = ovg.observed.shape[1]

    # One loop body in the program (not K unrolled copies): the writes stay
    # in order, so a node listed twice gets its later view.
    def one(j, ovg):
        i = nodes[j]
        ii = jnp.maximum(i, 0)
        d = ovg.pos[ii] - here
        direction = jnp.arctan2(d[1], d[0])
        gap = jnp.abs(jnp.angle(jnp.exp(1j * (view_headings - direction))))
        v = jnp.argmin(gap)
        slot = placeholder_index(view_headings[v], p)
        ok = (i >= 0) & (i != ovg.current) & ~ovg.visited[ii]
        upd = (jnp.arange(p) == slot) & ok
        return write_placeholders(ovg, ii, upd, jnp.broadcast_to(view_feats[v], (p, view_feats.shape[1])), t)

    ovg = jax.lax.fori_loop(0, nodes.shape[0], one, ovg)
    return ovg


def visit(ovg: OVG, node: jax.Array, t: jax.Array | int = -1) -> OVG:
    """Mark ``node`` visited at step ``t`` and make it current (no-op for -1)."""
    ok = node >= 0
    n = ovg.pos.shape[0]
    row = (jnp.arange(n) == node) & ok
    first = row & ~ovg.visited
    return ovg._replace(
        visited=ovg.visited | row,
        visit_time=jnp.where(first, t, ovg.visit_time),
        current=jnp.where(ok, node, ovg.current).astype(jnp.int32),
    )


def navigable_directions(spec: OVGSpec, pano_depth: jax.Array, clearance_m: float = 0.3) -> jax.Array:
    """bool[V]: panorama view k is clear to ``edge_length_m + clearance_m``
    in its central band (the middle third of its columns, rows from the
    horizon down to the image's lower quarter; 0 = no reading, skipped)."""
    v, h, w = pano_depth.shape
    band = pano_depth[:, h // 2 : (3 * h) // 4, w // 3 : w - w // 3]
    band = jnp.where(band > 0, band, jnp.inf)
    return jnp.min(band.reshape(v, -1), axis=1) >= spec.edge_length_m + clearance_m


def expand_panorama(
    ovg: OVG, spec: OVGSpec, pano_depth: jax.Array, view_headings: jax.Array, t: jax.Array
) -> tuple[OVG, jax.Array]:
    """Candidates ``edge_length_m`` away in every navigable panorama direction
    (merged with nodes within ``merge_radius_m``, joined to the current node).

    An option beside :func:`expand` (``OVGSpec.panorama_candidates``): it lets
    an agent see openings to its sides and behind it without turning.

    Returns:
      (ovg, added int32[V]): node of each direction, -1 where not navigable.
    """
    clear = navigable_directions(spec, pano_depth)
    here = ovg.pos[ovg.current]

    def one(k, carry):  # one loop body in the program, the views in order
        ovg, idx = carry
        point = here + spec.edge_length_m * jnp.stack([jnp.cos(view_headings[k]), jnp.sin(view_headings[k])])
        grown, i = add_node(ovg, point, spec.merge_radius_m, t)
        i = jnp.where(clear[k], i, -1)
        grown = connect(grown, ovg.current, i, t)
        ovg = jax.tree_util.tree_map(lambda a, b: jnp.where(clear[k], a, b), grown, ovg)
        return ovg, idx.at[k].set(i)

    return jax.lax.fori_loop(0, pano_depth.shape[0], one, (ovg, jnp.full(pano_depth.shape[0], -1, jnp.int32)))


def panorama_links(
    ovg: OVG, spec: OVGSpec, pano_depth: jax.Array, view_headings: jax.Array, t: jax.Array, clearance_m: float = 0.3
) -> OVG:
    """Extra edges from the depth-based navigability check of the 12 directions.

    Direction k is navigable when the central band of panorama view k (the
    middle third of its columns, rows from the horizon down to the image's
    lower quarter) is clear to ``edge_length_m + clearance_m``. Every node
    lying in a navigable direction (within ``link_tolerance_deg``) at a
    distance between ``merge_radius_m`` and ``edge_length_m + merge_radius_m``
    is joined to the current node.

    Args:
      pano_depth: float32[V, h, w] panorama depth (0 = no reading, skipped);
      view_headings: float32[V] global headings of the views.
    """
    clear = navigable_directions(spec, pano_depth, clearance_m)
    here = ovg.pos[ovg.current]
    d = ovg.pos - here
    dist = jnp.linalg.norm(d, axis=-1)
    ang = jnp.arctan2(d[:, 1], d[:, 0])
    gap = jnp.abs(jnp.angle(jnp.exp(1j * (ang[:, None] - view_headings[None, :]))))  # [N, V]
    aligned = jnp.any((gap <= math.radians(spec.link_tolerance_deg)) & clear[None, :], axis=1)
    near = (dist >= spec.merge_radius_m) & (dist <= spec.edge_length_m + spec.merge_radius_m)
    link = ovg.valid & aligned & near & (jnp.arange(ovg.pos.shape[0]) != ovg.current)
    n = ovg.pos.shape[0]
    row = jnp.arange(n) == ovg.current
    mask = (row[:, None] & link[None, :]) | (link[:, None] & row[None, :])
    fresh = mask & (ovg.edges == 0)
    length = jnp.maximum(jnp.linalg.norm(ovg.pos[:, None] - ovg.pos[None, :], axis=-1), 1e-3)
    return ovg._replace(edges=jnp.where(fresh, length, ovg.edges), edge_time=jnp.where(fresh, t, ovg.edge_time))
