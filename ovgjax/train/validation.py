"""Scoring a model on held-out snapshots: the loss, NRS / ESA / MDT, and the
baselines a model must beat (the best constant, a random candidate, every
feature-free rule), overall and per collecting policy."""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.dataset.collect import POLICIES
from ovgjax.dataset.snapshots import TrajectoryStore, fitted, goal_cosines, snapshot_batch
from ovgjax.ovg.ranking import RULES
from ovgjax.perception.features import GoalTables
from ovgjax.train.metrics import ovgnet_metrics, random_nrs, rule_metrics, summarise
from ovgjax.train.trainer import Hyper, TrainConfig, loss_mask, predict


def _padded(idx: np.ndarray, size: int) -> jax.Array:
    """int32[size]: ``idx`` padded with its last entry, so that every batch
    of a pass has one shape and the pass compiles once."""
    return jnp.asarray(np.concatenate([idx, np.full(size - len(idx), idx[-1])]), jnp.int32)


@partial(jax.jit, static_argnums=2)
def _value_sums(store: TrajectoryStore, goals: GoalTables, keep_unlabelled: bool, idx: jax.Array) -> jax.Array:
    """float32[B, 2]: each snapshot's sum of fitted values and their count."""
    snap = snapshot_batch(store, idx, goals)
    mask = fitted(snap, keep_unlabelled)
    return jnp.stack([jnp.where(mask, snap.labels, 0).sum(-1), mask.sum(-1)], -1)


def mean_value(
    store: TrajectoryStore, goals: GoalTables, max_snapshots: int = 4096, keep_unlabelled: bool = False
) -> float:
    """The mean object value of the fitted nodes of ``store``'s snapshots (of
    an evenly spaced subset of at most ``max_snapshots``): the prediction of
    a constant model fitted to them."""
    n = store.snapshots.shape[0]
    idx = np.unique(np.linspace(0, n - 1, min(n, max_snapshots)).astype(np.int64))
    size = max(1, min(256, len(idx)))
    total = np.zeros(2)
    for s in range(0, len(idx), size):
        part = idx[s : s + size]
        total += np.asarray(_value_sums(store, goals, keep_unlabelled, _padded(part, size)), np.float64)[
            : len(part)
        ].sum(0)
    return total[0] / max(total[1], 1.0)


_goal_cosines = jax.jit(goal_cosines)


@partial(jax.jit, static_argnums=1)
def _evaluate_batch(params, cfg: TrainConfig, store: TrajectoryStore, goals: GoalTables, cosines, idx: jax.Array, key):
    """Everything :func:`evaluate` reads from the snapshots ``idx``, per
    snapshot: the loss's seven sums float32[B, 7], OVGNet's metrics, a
    random pick's expected NRS, each rule's metrics and the source."""
    v_hat, snap = predict(params, cfg, store, goals, idx, cosines)
    b, v, mask = snap.graphs, snap.labels, loss_mask(cfg, snap)
    real = (b.edges > 0) & mask[..., :, None] & mask[..., None, :]
    dv = v[..., :, None] - v[..., None, :]
    dh = v_hat[..., :, None] - v_hat[..., None, :]
    sums = jnp.stack(
        [
            jnp.where(mask, (v_hat - v) ** 2, 0).sum(-1),
            mask.sum(-1),
            jnp.where(mask, v, 0).sum(-1),
            jnp.where(mask, v**2, 0).sum(-1),
            jnp.where(real, (dv - dh) ** 2, 0).sum((-2, -1)),
            real.sum((-2, -1)),
            jnp.where(real, dv**2, 0).sum((-2, -1)),
        ],
        -1,
    )
    rules = rule_metrics(snap, key, cfg.keep_unlabelled)
    return sums, ovgnet_metrics(v_hat, v, b, mask), random_nrs(b, v, mask), rules, snap.source


def evaluate(
    params,
    cfg: TrainConfig,
    store: TrajectoryStore,
    goals: GoalTables,
    hyper: Hyper,
    batch: int = 256,
    constant: float | None = None,
) -> dict[str, float]:
    """Validation loss and NRS / ESA / MDT over every snapshot of ``store``,
    with the baselines a model must beat: ``const_loss``, the loss of the
    constant prediction ``constant`` (default: the mean value of ``store``'s
    own fitted nodes, the best constant), ``random_nrs``, a random
    candidate's expected NRS, and ``rules``, the metrics of every
    feature-free rule (``ovgjax.ovg.ranking``) on the same snapshots, with
    ``best_rule_nrs`` the best of them. Losses are means over every fitted
    node (``TrainConfig.keep_unlabelled``) and the real edges between them;
    a constant c scores alpha * mean (c - v)^2 plus beta * the mean squared
    value difference across edges."""
    n = store.snapshots.shape[0]
    size = max(1, min(batch, n))
    # The compiled scoring is keyed by what it reads (the model, which nodes are fitted), so runs of
    # other lengths or batches share it.
    scoring = TrainConfig(model=cfg.model, keep_unlabelled=cfg.keep_unlabelled)
    parts, sums = [], np.zeros(7)  # err2, nodes, v, v2, adj err2, edges, dv2
    rand, rules, sources = [], {r: [] for r in RULES}, []
    cosines = _goal_cosines(store, goals)  # once for every batch
    for s in range(0, n, size):
        k = min(size, n - s)
        idx = _padded(np.arange(s, s + k), size)
        out = _evaluate_batch(params, scoring, store, goals, cosines, idx, jax.random.key(s))
        got = jax.device_get(jax.tree_util.tree_map(lambda x: x[:k], out))  # one transfer a batch
        batch_sums, metrics, batch_rand, batch_rules, source = got
        sums += np.asarray(batch_sums, np.float64).sum(0)
        parts.append(metrics)
        rand.append(np.asarray(batch_rand))
        sources.append(np.asarray(source))
        for name, m in batch_rules.items():
            rules[name].append(m)
    cat = lambda ms: jax.tree_util.tree_map(lambda *x: np.concatenate(x), *ms)
    merged = cat(parts)
    out = summarise(merged)
    out["rules"] = {name: summarise(cat(ms)) for name, ms in rules.items()}
    out["best_rule_nrs"] = max(r["nrs"] for r in out["rules"].values())
    # The same metrics on the snapshots of each collecting policy (oracle paths, the agents' own graphs).
    source = np.concatenate(sources)
    pick = lambda m, k: jax.tree_util.tree_map(lambda x: x[source == k], m)
    out["by_source"] = {}
    for k in np.unique(source):
        name = POLICIES[int(k)] if 0 <= k < len(POLICIES) else str(int(k))
        part = summarise(pick(merged, k))
        part["rules"] = {r: summarise(pick(cat(ms), k)) for r, ms in rules.items()}
        part["best_rule_nrs"] = max(r["nrs"] for r in part["rules"].values())
        out["by_source"][name] = part
    err2, nodes, v1, v2, adj, edges, dv2 = sums
    nodes, edges = max(nodes, 1.0), max(edges, 1.0)
    alpha, beta = float(hyper.alpha), float(hyper.beta)
    out["loss"] = alpha * err2 / nodes + beta * adj / edges
    c = v1 / nodes if constant is None else constant
    out["const_loss"] = alpha * (v2 / nodes - 2 * c * v1 / nodes + c * c) + beta * dv2 / edges
    out["constant"] = c
    rand, has = np.concatenate(rand), np.asarray(merged.has_candidate)
    out["random_nrs"] = float(rand[has].mean()) if has.any() else 0.0
    return out
