"""Training data: trajectories stored once, snapshots derived on device.

Snapshots along one trajectory share almost everything, so the store keeps
each trajectory's *final* OVG with the step at which every node appeared and
was visited, every edge appeared and every placeholder got its value, and
the visual features in one deduplicated table addressed by index. The
snapshot at step t is a mask of that: nodes with ``node_time <= t``, edges
with ``edge_time <= t``, placeholders with ``obs_time <= t``, visited where
``visit_time <= t``. A snapshot is taken at each decision point, the steps at
which the agent reached a node. (A placeholder rewritten by a later view
shows from its last writing on.)

The whole store sits in device memory; :func:`snapshot_batch` gathers a batch
of snapshots inside ``jit`` with fixed shapes.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.model.ovgnet import GraphBatch
from ovgjax.perception.features import GoalTables


class TrajectoryStore(NamedTuple):
    """R trajectories of N-node OVGs (P placeholders, F table rows of D).

    Attributes:
      pos: float32[R, N, 2]; node_time, visit_time: int32[R, N] (-1 never);
      edges: float32[R, N, N]; edge_time: int32[R, N, N];
      feat_idx: int32[R, N, P] row of ``table`` (-1 none); obs_time:
      int32[R, N, P]; values: float32[R, N] oracle object values; goal:
      int32[R] goal category; table: float32[F, D] distinct features;
      snapshots: int32[S, 2] (trajectory, step) of every snapshot.
    """

    pos: jax.Array
    node_time: jax.Array
    visit_time: jax.Array
    edges: jax.Array
    edge_time: jax.Array
    feat_idx: jax.Array
    obs_time: jax.Array
    values: jax.Array
    goal: jax.Array
    table: jax.Array
    snapshots: jax.Array


def from_ovgs(ovgs, values: np.ndarray, goals: np.ndarray) -> TrajectoryStore:
    """Host side: a store from a batch of final OVGs (leading axis R).

    Args:
      ovgs: ``ovgjax.ovg.OVG`` with a leading axis; values: float32[R, N]
        oracle object values; goals: int32[R].
    """
    feat = np.asarray(ovgs.feat)
    observed = np.asarray(ovgs.observed)
    r, n, p, d = feat.shape
    rows = feat[observed]
    table, inverse = np.unique(rows, axis=0, return_inverse=True)
    idx = np.full((r, n, p), -1, np.int32)
    idx[observed] = inverse.reshape(-1)
    visit_time = np.asarray(ovgs.visit_time)
    snaps = [(i, int(t)) for i in range(r) for t in np.unique(visit_time[i][visit_time[i] >= 0])]
    return TrajectoryStore(
        pos=np.asarray(ovgs.pos, np.float32), node_time=np.asarray(ovgs.node_time), visit_time=visit_time,
        edges=np.asarray(ovgs.edges, np.float32), edge_time=np.asarray(ovgs.edge_time), feat_idx=idx,
        obs_time=np.where(observed, np.asarray(ovgs.obs_time), -1).astype(np.int32),
        values=np.asarray(values, np.float32), goal=np.asarray(goals, np.int32),
        table=table.astype(np.float32) if table.size else np.zeros((1, d), np.float32),
        snapshots=np.array(snaps, np.int32).reshape(-1, 2),
    )


def concat(stores: list[TrajectoryStore]) -> TrajectoryStore:
    """One store from several (feature tables merged, indices shifted)."""
    offset_rows, offset_traj, parts = 0, 0, []
    for s in stores:
        idx = np.where(s.feat_idx >= 0, s.feat_idx + offset_rows, -1)
        snaps = s.snapshots + np.array([offset_traj, 0], np.int32)
        parts.append(s._replace(feat_idx=idx, snapshots=snaps))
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


def snapshot_batch(store: TrajectoryStore, idx: jax.Array, goals: GoalTables) -> tuple[GraphBatch, jax.Array]:
    """The snapshots ``store.snapshots[idx]`` as a GraphBatch and labels float32[B, N].

    psi is the aggregated commonsense score of each placeholder (0 where
    unobserved); mu is (x, y, visited, goal embedding).
    """
    tr, t = store.snapshots[idx, 0], store.snapshots[idx, 1]
    tt = t[:, None]
    node_time = store.node_time[tr]
    valid = (node_time >= 0) & (node_time <= tt)
    vt = store.visit_time[tr]
    visited = valid & (vt >= 0) & (vt <= tt)
    et = store.edge_time[tr]
    edges = jnp.where((et >= 0) & (et <= t[:, None, None]), store.edges[tr], 0.0)
    ot = store.obs_time[tr]
    fi = store.feat_idx[tr]
    observed = (fi >= 0) & (ot >= 0) & (ot <= t[:, None, None]) & valid[..., None]
    feat = jnp.where(observed[..., None], store.table[jnp.maximum(fi, 0)], 0.0)  # [B, N, P, D]
    goal = store.goal[tr]
    unit = feat / jnp.maximum(jnp.linalg.norm(feat, axis=-1, keepdims=True), 1e-9)
    psi = jnp.where(observed, jnp.einsum("bnpd,bd->bnp", unit, goals.prior_emb[goal]), 0.0)
    b, n = valid.shape
    pos = jnp.where(valid[..., None], store.pos[tr], 0.0)
    mu = jnp.concatenate([pos, visited[..., None].astype(jnp.float32),
                          jnp.broadcast_to(goals.goal_emb[goal][:, None], (b, n, goals.goal_emb.shape[1]))], -1)
    mu = jnp.where(valid[..., None], mu, 0.0)
    batch = GraphBatch(visual=feat.reshape(b, n, -1), psi=psi, mu=mu, edges=edges, valid=valid)
    labels = jnp.where(valid, store.values[tr], 0.0)
    return batch, labels


def candidates(batch: GraphBatch) -> jax.Array:
    """bool[B, N]: candidate (valid, not visited) nodes of a snapshot batch."""
    return batch.valid & (batch.mu[..., 2] < 0.5)


def to_device(store: TrajectoryStore) -> TrajectoryStore:
    return TrajectoryStore(*(jnp.asarray(x) for x in store))


__all__ = ["TrajectoryStore", "candidates", "concat", "from_ovgs", "naive_snapshot_bytes", "nbytes",
           "snapshot_batch", "to_device"]
