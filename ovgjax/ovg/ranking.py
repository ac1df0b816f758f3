"""How well a node scoring ranks the candidates of one OVG, and the
feature-free rules any learned score must beat. Pure, per graph (vmap for
batches); shared by offline validation (``ovgjax.train.metrics``) and the
agent's own decisions ("online", ``ovgjax.nav.ovgnav``).

    NRS = 1 - (rank(n_k) - 1) / |N_c|: n_k the candidate of highest score,
          rank its oracle rank among the candidates (1 = best; ties with
          n_k count in its favour).
    ESA = accuracy of the sign of s_i - s_k over adjacent pairs of scored
          nodes (pairs whose true values tie are skipped).
    MDT = distance (m, Euclidean in the start frame) from n_k to the oracle
          top-1 candidate.

The reference code's definitions, where they differ, are kept beside them:
ESA per graph (the mean over its directed edges, a tie of either difference
counted wrong), then averaged over graphs; MDT between the highest-scored
and the truly best of *all* scored nodes, visited ones included.

The rules use no feature of the nodes' views, only the graph's bookkeeping;
ties are broken at random:

    random          a uniform score
    newest          the candidate added last (node_time)
    farthest        the candidate farthest from the start
    nearest         the candidate nearest the agent's node
    least_observed  the candidate with the fewest observed placeholders
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

RULES = ("random", "newest", "farthest", "nearest", "least_observed")


class Ranking(NamedTuple):
    """One graph's ranking metrics (float32[] each; has_candidate bool[]).

    nrs and mdt_m are 0 without a candidate; esa_correct / esa_pairs count
    the adjacent pairs. In the reference code's definitions: esa_ref the
    graph's own ESA (0 where ``edge_pairs``, its directed edges, is 0) and
    mdt_ref_m over all scored nodes.
    """

    nrs: jax.Array
    mdt_m: jax.Array
    has_candidate: jax.Array
    esa_correct: jax.Array
    esa_pairs: jax.Array
    esa_ref: jax.Array
    edge_pairs: jax.Array
    mdt_ref_m: jax.Array


def ranking(
    score: jax.Array, v: jax.Array, cand: jax.Array, scored: jax.Array, edges: jax.Array, pos: jax.Array
) -> Ranking:
    """Metrics of ``score`` float32[N] against true values ``v`` float32[N].

    Args:
      cand: bool[N] the candidates chosen among; scored: bool[N] nodes whose
      true value counts (valid and labelled) for ESA; edges: float32[N, N]
      lengths (0 = none); pos: float32[N, 2] positions (m).
    """
    n_c = cand.sum()
    chosen = jnp.argmax(jnp.where(cand, score, -jnp.inf))
    rank = 1 + jnp.sum(cand & (v > v[chosen]))
    nrs = 1.0 - (rank - 1) / jnp.maximum(n_c, 1)
    best = jnp.argmax(jnp.where(cand, v, -jnp.inf))
    mdt = jnp.linalg.norm(pos[chosen] - pos[best])
    real = (edges > 0) & scored[:, None] & scored[None, :]
    dv = v[:, None] - v[None, :]
    ds = score[:, None] - score[None, :]
    counted = real & (dv != 0)
    correct = counted & (jnp.sign(dv) == jnp.sign(ds))
    has = n_c > 0
    pairs = real.sum().astype(jnp.float32)
    esa_ref = jnp.sum(real & (dv * ds > 0)) / jnp.maximum(pairs, 1.0)
    top_score = jnp.argmax(jnp.where(scored, score, -jnp.inf))
    top_v = jnp.argmax(jnp.where(scored, v, -jnp.inf))
    return Ranking(
        jnp.where(has, nrs, 0.0),
        jnp.where(has, mdt, 0.0),
        has,
        correct.sum().astype(jnp.float32),
        counted.sum().astype(jnp.float32),
        esa_ref.astype(jnp.float32),
        pairs,
        jnp.where(scored.any(), jnp.linalg.norm(pos[top_score] - pos[top_v]), 0.0),
    )


def random_nrs(v: jax.Array, cand: jax.Array) -> jax.Array:
    """float32[]: the expected NRS of a uniformly random candidate choice."""
    n_c = jnp.maximum(cand.sum(), 1)
    ranks = 1 + jnp.sum(cand[None, :] & (v[None, :] > v[:, None]), -1)  # rank of each node
    mean_rank = jnp.sum(jnp.where(cand, ranks, 0)) / n_c
    return 1.0 - (mean_rank - 1) / n_c


def rule_scores(
    pos: jax.Array, node_time: jax.Array, n_observed: jax.Array, current: jax.Array, key: jax.Array
) -> jax.Array:
    """float32[len(RULES), N]: each rule's score of every node (higher is chosen).

    Args:
      pos: float32[N, 2] start frame (the start is the origin); node_time:
      int32[N] step each node appeared; n_observed: int32[N] observed
      placeholders; current: int32[] the agent's node; key: tie-breaking.
    """
    n = pos.shape[0]
    noise = jax.random.uniform(key, (n,))
    # Every rule's score is an integer-like or metric quantity well above
    # 1e-3 apart; the small uniform term only orders its ties.
    tie = 1e-4 * noise
    far = jnp.linalg.norm(pos, axis=-1)
    near = -jnp.linalg.norm(pos - pos[current], axis=-1)
    return jnp.stack(
        [noise, node_time.astype(jnp.float32) + tie, far + tie, near + tie, -n_observed.astype(jnp.float32) + tie]
    )


__all__ = ["RULES", "Ranking", "random_nrs", "ranking", "rule_scores"]
