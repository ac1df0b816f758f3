"""OVGNet metrics over snapshots (DESIGN.md section 3).

    NRS = 1 - (rank(n_k) - 1) / |N_c|: n_k the candidate of highest predicted
          value, rank its oracle rank among the candidates (1 = best).
    ESA = accuracy of the sign of v_i - v_k over adjacent pairs (pairs whose
          true values tie are skipped).
    MDT = distance (m, Euclidean in the start frame) from n_k to the oracle
          top-1 candidate.
Snapshots without a candidate are skipped.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from ovgjax.dataset.snapshots import candidates
from ovgjax.model.ovgnet import GraphBatch


class OVGNetMetrics(NamedTuple):
    """Per snapshot: nrs, mdt_m float32[B]; has_candidate bool[B]; and the ESA
    counts correct, pairs float32[B]."""

    nrs: jnp.ndarray
    mdt_m: jnp.ndarray
    has_candidate: jnp.ndarray
    esa_correct: jnp.ndarray
    esa_pairs: jnp.ndarray


def ovgnet_metrics(v_hat: jnp.ndarray, v: jnp.ndarray, batch: GraphBatch) -> OVGNetMetrics:
    """Metrics of predictions v_hat float32[B, N] against oracle values v."""
    cand = candidates(batch)
    n_c = cand.sum(-1)
    chosen = jnp.argmax(jnp.where(cand, v_hat, -jnp.inf), -1)
    v_chosen = jnp.take_along_axis(v, chosen[:, None], 1)[:, 0]
    rank = 1 + jnp.sum(cand & (v > v_chosen[:, None]), -1)
    nrs = 1.0 - (rank - 1) / jnp.maximum(n_c, 1)
    best = jnp.argmax(jnp.where(cand, v, -jnp.inf), -1)
    pos = batch.mu[..., :2]
    pick = lambda i: jnp.take_along_axis(pos, i[:, None, None], 1)[:, 0]
    mdt = jnp.linalg.norm(pick(chosen) - pick(best), axis=-1)
    real = (batch.edges > 0) & batch.valid[..., :, None] & batch.valid[..., None, :]
    dv = v[..., :, None] - v[..., None, :]
    dh = v_hat[..., :, None] - v_hat[..., None, :]
    counted = real & (dv != 0)
    correct = counted & (jnp.sign(dv) == jnp.sign(dh))
    has = n_c > 0
    return OVGNetMetrics(jnp.where(has, nrs, 0.0), jnp.where(has, mdt, 0.0), has,
                         correct.sum((-1, -2)).astype(jnp.float32), counted.sum((-1, -2)).astype(jnp.float32))


def summarise(m: OVGNetMetrics) -> dict[str, float]:
    """Means over the snapshots that have candidates; ESA pooled over pairs."""
    has = m.has_candidate
    k = jnp.maximum(has.sum(), 1)
    return {"nrs": float((m.nrs * has).sum() / k), "mdt_m": float((m.mdt_m * has).sum() / k),
            "esa": float(m.esa_correct.sum() / jnp.maximum(m.esa_pairs.sum(), 1)),
            "snapshots": int(has.sum())}


def random_nrs(batch: GraphBatch, v: jnp.ndarray) -> jnp.ndarray:
    """float32[B]: the expected NRS of a uniformly random candidate choice."""
    cand = candidates(batch)
    n_c = jnp.maximum(cand.sum(-1), 1)
    ranks = 1 + jnp.sum(cand[:, None, :] & (v[:, None, :] > v[:, :, None]), -1)  # rank of each node
    mean_rank = jnp.sum(jnp.where(cand, ranks, 0), -1) / n_c
    return 1.0 - (mean_rank - 1) / n_c
