"""OVGNet metrics over snapshots (NRS, ESA, MDT: ``ovgjax.ovg.ranking``),
and the same metrics for the feature-free rules on the same snapshots.

Snapshots without a candidate are skipped. Nodes whose label fell back to 0
(no navigable cell within the snap radius) are left out of the candidates
and of the ESA pairs unless ``known`` is None.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.dataset.snapshots import Snapshots, candidates, fitted
from ovgjax.model.ovgnet import GraphBatch
from ovgjax.ovg import ranking as rk


class OVGNetMetrics(NamedTuple):
    """Per snapshot: nrs, mdt_m float32[B]; has_candidate bool[B]; the ESA
    counts correct, pairs float32[B]; and the reference code's definitions
    (``ovgjax.ovg.ranking``): esa_ref, edge_pairs, mdt_ref_m float32[B]."""

    nrs: jnp.ndarray
    mdt_m: jnp.ndarray
    has_candidate: jnp.ndarray
    esa_correct: jnp.ndarray
    esa_pairs: jnp.ndarray
    esa_ref: jnp.ndarray
    edge_pairs: jnp.ndarray
    mdt_ref_m: jnp.ndarray


def _scored(batch: GraphBatch, known: jnp.ndarray | None) -> jnp.ndarray:
    return batch.valid if known is None else batch.valid & known


def ovgnet_metrics(
    v_hat: jnp.ndarray, v: jnp.ndarray, batch: GraphBatch, known: jnp.ndarray | None = None
) -> OVGNetMetrics:
    """Metrics of scores v_hat float32[B, N] against oracle values v; ``known``
    bool[B, N] the labelled nodes (None: every valid node)."""
    scored = _scored(batch, known)
    m = jax.vmap(rk.ranking)(v_hat, v, candidates(batch) & scored, scored, batch.edges, batch.mu[..., :2])
    return OVGNetMetrics(*m)


def rule_metrics(snap: Snapshots, key: jnp.ndarray, keep_unlabelled: bool = False) -> dict[str, OVGNetMetrics]:
    """The metrics of every feature-free rule (``ovgjax.ovg.ranking.RULES``) on ``snap``."""
    g = snap.graphs
    p = g.psi.shape[-1]
    d = g.visual.shape[-1] // p
    observed = jnp.any(g.visual.reshape(*g.valid.shape, p, d) != 0, -1).sum(-1)
    keys = jax.random.split(key, g.valid.shape[0])
    scores = jax.vmap(rk.rule_scores)(g.mu[..., :2], snap.node_time, observed, snap.current, keys)  # [B, R, N]
    scored = fitted(snap, keep_unlabelled)
    return {name: ovgnet_metrics(scores[:, i], snap.labels, g, scored) for i, name in enumerate(rk.RULES)}


def summarise(m: OVGNetMetrics) -> dict[str, float]:
    """Means over the snapshots that have candidates; ESA pooled over pairs.
    In the reference code's definitions: ``esa_ref`` the mean of each
    snapshot's own ESA over the snapshots with an edge, ``mdt_ref_m`` over
    all scored nodes. Computed on the host (numpy)."""
    m = OVGNetMetrics(*(np.asarray(x) for x in m))
    has = m.has_candidate
    k = np.maximum(has.sum(), 1)
    edged = (m.edge_pairs > 0) & has
    return {
        "nrs": float((m.nrs * has).sum() / k),
        "mdt_m": float((m.mdt_m * has).sum() / k),
        "esa": float(m.esa_correct.sum() / np.maximum(m.esa_pairs.sum(), 1)),
        "esa_ref": float((m.esa_ref * edged).sum() / np.maximum(edged.sum(), 1)),
        "mdt_ref_m": float((m.mdt_ref_m * has).sum() / k),
        "snapshots": int(has.sum()),
    }


def random_nrs(batch: GraphBatch, v: jnp.ndarray, known: jnp.ndarray | None = None) -> jnp.ndarray:
    """float32[B]: the expected NRS of a uniformly random candidate choice."""
    return jax.vmap(rk.random_nrs)(v, candidates(batch) & _scored(batch, known))
