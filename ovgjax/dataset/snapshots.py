"""Training data: trajectories stored once, snapshots derived on device.

Snapshots along one trajectory share almost everything, so the store keeps
each trajectory's *final* OVG with the step at which every node appeared and
was visited and every edge appeared, every placeholder's last value with the
step it was written, and every *earlier* value a later write replaced with
the steps it was live (the OVG's history log, ``ovgjax.ovg.OVGSpec.history``).
Visual features sit in one deduplicated table addressed by index.

The snapshot at step t is the live OVG at t, exactly: nodes with
``node_time <= t``, edges with ``edge_time <= t``, visited where
``visit_time <= t``, and each placeholder's value as of t -- the last value
when it was written at or before t, else the superseded value that was live
at t (``hist_from <= t < hist_until``), else unobserved. Snapshots are taken
at the trajectory's decision steps (where the agent updated its OVG and, for
an OVG agent, asked its value function), with the node the agent stood on.
A trajectory whose history log overflowed keeps only the snapshots before
its first loss.

The whole store sits in device memory; :func:`snapshot_batch` gathers a batch
of snapshots inside ``jit`` with fixed shapes.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.model.ovgnet import GraphBatch
from ovgjax.perception.features import GoalTables, geometry_columns


class TrajectoryStore(NamedTuple):
    """R trajectories of N-node OVGs (P placeholders, L history records, F
    table rows of D).

    Attributes:
      pos: float32[R, N, 2]; node_time, visit_time: int32[R, N] (-1 never);
      edges: float32[R, N, N]; edge_time: int32[R, N, N];
      feat_idx: int32[R, N, P] row of ``table`` of the last value (-1 none);
      obs_time: int32[R, N, P] step of the last value;
      hist_idx: int32[R, L] row of ``table`` of a superseded value (-1 none);
      hist_slot: int32[R, L] its placeholder, node * P + k (-1 none);
      hist_from, hist_until: int32[R, L] it was live for from <= t < until;
      values: float32[R, N] oracle object values; known: bool[R, N] the
      value was read from the geodesic field (False: no navigable cell within
      the snap radius, the value fell back to 0); goal: int32[R] goal
      category; source: int32[R] index of the collecting policy (the
      manifest names them); house: int32[R] the house's seed (training can
      hold some houses out to select its model on); table: float32[F, D]
      distinct features;
      snapshots: int32[S, 3] (trajectory, step, current node) of every
      snapshot.
    """

    pos: jax.Array
    node_time: jax.Array
    visit_time: jax.Array
    edges: jax.Array
    edge_time: jax.Array
    feat_idx: jax.Array
    obs_time: jax.Array
    hist_idx: jax.Array
    hist_slot: jax.Array
    hist_from: jax.Array
    hist_until: jax.Array
    values: jax.Array
    known: jax.Array
    goal: jax.Array
    source: jax.Array
    house: jax.Array
    table: jax.Array
    snapshots: jax.Array


class Snapshots(NamedTuple):
    """A batch of B snapshots as OVGNet sees them, with what the labels and
    the feature-free rules need.

    Attributes:
      graphs: GraphBatch; labels: float32[B, N] oracle object values (0 on
      padding); known: bool[B, N] valid nodes whose label was read from the
      field; node_time: int32[B, N] step each node appeared (-1 padding);
      current: int32[B] the node the agent stood on; source: int32[B] the
      collecting policy.
    """

    graphs: GraphBatch
    labels: jax.Array
    known: jax.Array
    node_time: jax.Array
    current: jax.Array
    source: jax.Array


def from_ovgs(
    ovgs,
    values: np.ndarray,
    known: np.ndarray,
    goals: np.ndarray,
    decisions: np.ndarray,
    current: np.ndarray,
    source: int | np.ndarray = 0,
    house: int | np.ndarray = -1,
) -> tuple[TrajectoryStore, dict]:
    """Host side: a store from a batch of final OVGs (leading axis R).

    Args:
      ovgs: ``ovgjax.ovg.OVG`` with a leading axis (kept with a history log);
      values: float32[R, N] oracle object values; known: bool[R, N];
      goals: int32[R]; decisions: bool[T, R] the steps at which each
      trajectory decided; current: int32[T, R] the agent's node at each step;
      source: the collecting policy's index (one, or int32[R]); house: the
      house seed (one, or int32[R]; -1 unknown).

    Returns:
      (store, counts): counts of snapshots ``taken`` and ``dropped`` (after
      a history overflow) and of trajectories whose log ``overflowed``.
    """
    feat = np.asarray(ovgs.feat)
    observed = np.asarray(ovgs.observed)
    r, n, p, d = feat.shape
    hist_count = np.asarray(ovgs.hist_count)
    width = int(hist_count.max()) if r else 0
    hist_feat = np.asarray(ovgs.hist_feat)[:, :width]
    in_log = np.arange(width)[None, :] < hist_count[:, None]
    rows = np.concatenate([feat[observed], hist_feat[in_log]])
    table, inverse = dedupe_rows(rows)
    n_obs = int(observed.sum())
    idx = np.full((r, n, p), -1, np.int32)
    idx[observed] = inverse[:n_obs]
    hist_idx = np.full((r, width), -1, np.int32)
    hist_idx[in_log] = inverse[n_obs:]
    lost_at = np.asarray(ovgs.hist_lost_at)
    decisions, current = np.asarray(decisions, bool), np.asarray(current, np.int32)
    snaps, dropped = [], 0
    for i in range(r):
        for t in np.flatnonzero(decisions[:, i]):
            if 0 <= lost_at[i] <= t:
                dropped += 1
                continue
            snaps.append((i, int(t), int(current[t, i])))
    never = lambda x: np.where(in_log, np.asarray(x)[:, :width], -1).astype(np.int32)
    store = TrajectoryStore(
        pos=np.asarray(ovgs.pos, np.float32),
        node_time=np.asarray(ovgs.node_time),
        visit_time=np.asarray(ovgs.visit_time),
        edges=np.asarray(ovgs.edges, np.float32),
        edge_time=np.asarray(ovgs.edge_time),
        feat_idx=idx,
        obs_time=np.where(observed, np.asarray(ovgs.obs_time), -1).astype(np.int32),
        hist_idx=hist_idx,
        hist_slot=never(ovgs.hist_slot),
        hist_from=never(ovgs.hist_from),
        hist_until=never(ovgs.hist_until),
        values=np.asarray(values, np.float32),
        known=np.asarray(known, bool) & np.asarray(ovgs.valid, bool),
        goal=np.asarray(goals, np.int32),
        source=np.broadcast_to(np.asarray(source, np.int32), (r,)).copy(),
        house=np.broadcast_to(np.asarray(house, np.int32), (r,)).copy(),
        table=table.astype(np.float32) if table.size else np.zeros((1, d), np.float32),
        snapshots=np.array(snaps, np.int32).reshape(-1, 3),
    )
    counts = {"taken": len(snaps), "dropped": dropped, "overflowed": int((lost_at >= 0).sum())}
    return store, counts


def dedupe_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(table float32[F, D] of the distinct rows, inverse int[R]) of ``rows``
    float32[R, D], with ``table[inverse] == rows`` exactly.

    Rows are keyed by their projection on a fixed random direction in
    float64 (``np.unique(axis=0)`` sorts whole rows and is ~20x slower); the
    result is checked against the rows, and two rows that share a key but
    differ fall back to the exact sort.
    """
    rows = np.ascontiguousarray(rows, np.float32)
    if rows.shape[0] == 0:
        return rows.reshape(0, rows.shape[1]), np.zeros(0, np.int64)
    direction = np.random.default_rng(0x76A).normal(size=rows.shape[1])
    key = rows.astype(np.float64) @ direction
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    table = rows[first]
    if not np.array_equal(table[inverse.reshape(-1)], rows):
        table, inverse = np.unique(rows, axis=0, return_inverse=True)
    return table, inverse.reshape(-1)


HISTORY_FIELDS = ("hist_idx", "hist_slot", "hist_from", "hist_until")


def concat(stores: list[TrajectoryStore]) -> TrajectoryStore:
    """One store from several (feature tables merged, indices shifted, history
    logs padded to the longest)."""
    width = max(s.hist_idx.shape[1] for s in stores)
    offset_rows, offset_traj, parts = 0, 0, []
    for s in stores:
        shift = lambda x: np.where(x >= 0, x + offset_rows, -1).astype(np.int32)
        pad = lambda x: np.pad(np.asarray(x), ((0, 0), (0, width - x.shape[1])), constant_values=-1)
        snaps = s.snapshots + np.array([offset_traj, 0, 0], np.int32)
        hist = {f: pad(getattr(s, f)) for f in HISTORY_FIELDS}
        hist["hist_idx"] = shift(hist["hist_idx"])
        parts.append(s._replace(feat_idx=shift(s.feat_idx), snapshots=snaps, **hist))
        offset_rows += s.table.shape[0]
        offset_traj += s.pos.shape[0]
    return TrajectoryStore(*(np.concatenate([getattr(p, f) for p in parts]) for f in TrajectoryStore._fields))


def nbytes(store: TrajectoryStore) -> int:
    return int(sum(np.asarray(x).nbytes for x in store))


def naive_snapshot_bytes(store: TrajectoryStore) -> int:
    """Bytes of one snapshot stored as a plain padded copy (features, edges,
    positions, flags, labels) in float32 / bool."""
    r, n, p = store.feat_idx.shape
    d = store.table.shape[1]
    return n * p * d * 4 + n * n * 4 + n * 2 * 4 + n * 3 + n * p + n * 4


def feature_rows(store: TrajectoryStore, tr: jax.Array, t: jax.Array) -> jax.Array:
    """int32[B, N, P]: the table row of every placeholder of trajectories
    ``tr`` int32[B] as of steps ``t`` int32[B] (-1 unobserved then)."""
    b = tr.shape[0]
    r, n, p = store.feat_idx.shape
    tt = t[:, None, None]
    ot, fi = store.obs_time[tr], store.feat_idx[tr]
    last = jnp.where((fi >= 0) & (ot >= 0) & (ot <= tt), fi, -1).reshape(b, n * p)
    hs = store.hist_slot[tr]
    live = (hs >= 0) & (store.hist_from[tr] <= t[:, None]) & (t[:, None] < store.hist_until[tr])
    # A superseded value is live only before the last write, so the two never meet.
    earlier = jax.vmap(lambda rows, slot, row: rows.at[slot].max(row, mode="drop"))(
        last, jnp.where(live, hs, n * p), jnp.where(live, store.hist_idx[tr], -1)
    )
    return earlier.reshape(b, n, p)


def goal_cosines(store: TrajectoryStore, goals: GoalTables) -> jax.Array:
    """float32[F, G]: the cosine of each feature table row with each goal's
    prior embedding, psi's values (``commonsense_score``,
    ``ovgjax.perception.features``); F * G * D products, so compute it once
    for the many batches drawn from one store."""
    unit = store.table / jnp.maximum(jnp.linalg.norm(store.table, axis=-1, keepdims=True), 1e-9)
    return unit @ goals.prior_emb.T


def snapshot_batch(
    store: TrajectoryStore, idx: jax.Array, goals: GoalTables, cosines: jax.Array | None = None
) -> Snapshots:
    """The snapshots ``store.snapshots[idx]`` (int32[B]) as OVGNet's input.

    psi is the aggregated commonsense score of each placeholder (0 where
    unobserved); mu is (x, y, visited, distance from the start, distance
    from the agent's node, goal embedding), as
    ``ovgjax.nav.values.graph_batch`` builds them from a live OVG.
    ``cosines``: :func:`goal_cosines` of ``store`` (computed here if None).
    psi is read from it, a row a placeholder: computed from the gathered
    features instead (normalised, then dotted), this function took 2.3 to 3
    times as long on a CPU and a training step 1.2 to 1.3 times
    (``docs/benchmarks.md``, "OVGNet training").
    """
    tr, t, current = store.snapshots[idx, 0], store.snapshots[idx, 1], store.snapshots[idx, 2]
    tt = t[:, None]
    node_time = store.node_time[tr]
    valid = (node_time >= 0) & (node_time <= tt)
    vt = store.visit_time[tr]
    visited = valid & (vt >= 0) & (vt <= tt)
    et = store.edge_time[tr]
    edges = jnp.where((et >= 0) & (et <= t[:, None, None]), store.edges[tr], 0.0)
    fi = feature_rows(store, tr, t)
    observed = (fi >= 0) & valid[..., None]
    rows = jnp.maximum(fi, 0)
    feat = jnp.where(observed[..., None], store.table[rows], 0.0)  # [B, N, P, D]
    goal = store.goal[tr]
    cosines = goal_cosines(store, goals) if cosines is None else cosines
    psi = jnp.where(observed, cosines[rows, goal[:, None, None]], 0.0)
    b, n = valid.shape
    pos = jnp.where(valid[..., None], store.pos[tr], 0.0)
    mu = jnp.concatenate(
        [
            geometry_columns(pos, visited, current),
            jnp.broadcast_to(goals.goal_emb[goal][:, None], (b, n, goals.goal_emb.shape[1])),
        ],
        -1,
    )
    mu = jnp.where(valid[..., None], mu, 0.0)
    graphs = GraphBatch(visual=feat.reshape(b, n, -1), psi=psi, mu=mu, edges=edges, valid=valid)
    labels = jnp.where(valid, store.values[tr], 0.0)
    return Snapshots(
        graphs, labels, valid & store.known[tr], jnp.where(valid, node_time, -1), current, store.source[tr]
    )


def fitted(snap: Snapshots, keep_unlabelled: bool = False) -> jax.Array:
    """bool[B, N]: the nodes a loss fits and the metrics score: the labelled
    ones, or every valid one with ``keep_unlabelled``."""
    return snap.graphs.valid if keep_unlabelled else snap.known


def candidates(batch: GraphBatch) -> jax.Array:
    """bool[B, N]: candidate (valid, not visited) nodes of a snapshot batch."""
    return batch.valid & (batch.mu[..., 2] < 0.5)


def to_device(store: TrajectoryStore) -> TrajectoryStore:
    return TrajectoryStore(*(jnp.asarray(x) for x in store))


def split_houses(store: TrajectoryStore, held_out: int) -> tuple[TrajectoryStore, TrajectoryStore]:
    """(kept, held out): the same arrays with the snapshots of the last
    ``held_out`` houses (by seed) moved to a second store, whose snapshots
    training never draws (a selection set from houses it does not learn).

    Raises:
      ValueError: when the store holds fewer than ``held_out + 1`` houses.
    """
    seeds = np.unique(np.asarray(store.house))
    if held_out < 1 or len(seeds) <= held_out:
        raise ValueError(
            f"cannot hold out {held_out} of the store's {len(seeds)} houses: keep at least one to train on"
        )
    out = np.isin(np.asarray(store.house), seeds[-held_out:])
    snaps = np.asarray(store.snapshots)
    away = out[snaps[:, 0]]
    return store._replace(snapshots=snaps[~away]), store._replace(snapshots=snaps[away])


__all__ = [
    "HISTORY_FIELDS",
    "Snapshots",
    "TrajectoryStore",
    "candidates",
    "concat",
    "dedupe_rows",
    "feature_rows",
    "fitted",
    "from_ovgs",
    "goal_cosines",
    "naive_snapshot_bytes",
    "nbytes",
    "snapshot_batch",
    "split_houses",
    "to_device",
]
