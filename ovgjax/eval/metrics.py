"""ObjectNav metrics: success, SPL, distance to success (as the paper defines them; docs/design.md).

    success_i = the agent called stop inside the goal's success region
    SPL       = (1/N) sum_i S_i * l_i / max(p_i, l_i)
    DTS_i     = geodesic distance from where the agent stopped to the region

with l_i the geodesic shortest path from the start to the success region and
p_i the path the agent travelled. Distances come from the house's geodesic
field of the goal category (0 inside the success region).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ovgjax.config import GRID


class EpisodeMetrics(NamedTuple):
    """Per-episode results: success bool[E], spl float32[E], dts_m float32[E]."""

    success: np.ndarray
    spl: np.ndarray
    dts_m: np.ndarray


def episode_metrics(
    called_stop, final_dist_m, shortest_m, travelled_m, success_tolerance_m: float = GRID.cell_size_m
) -> EpisodeMetrics:
    """Metrics of a batch of episodes.

    Args:
      called_stop: bool[E] the agent chose ``stop`` (not a timeout).
      final_dist_m: float[E] geodesic distance from the final position to the
        success region (+inf where unreachable).
      shortest_m: float[E] start-to-region geodesic distance (l_i).
      travelled_m: float[E] path length travelled (p_i).
      success_tolerance_m: distance to the region still counted as inside it
        (the grid's rasterisation: one cell).
    """
    called_stop = np.asarray(called_stop, bool)
    final = np.asarray(final_dist_m, np.float64)
    shortest = np.asarray(shortest_m, np.float64)
    travelled = np.asarray(travelled_m, np.float64)
    success = called_stop & (final <= success_tolerance_m)
    spl = np.where(success, shortest / np.maximum(np.maximum(travelled, shortest), 1e-9), 0.0)
    return EpisodeMetrics(success, spl.astype(np.float32), final.astype(np.float32))


def mean_ci(x: np.ndarray, z: float = 1.96) -> tuple[float, float]:
    """(mean, half-width of the normal-approximation 95% confidence interval)."""
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    half = z * x.std(ddof=1) / np.sqrt(x.size) if x.size > 1 else float("nan")
    return float(x.mean()), float(half)


def mcnemar_exact(success_a, success_b) -> tuple[int, int, float]:
    """Exact McNemar test of two agents' success on the same episodes.

    Returns (a_only, b_only, p): the discordant episodes (a succeeded where b
    failed, and the reverse) and the two-sided exact p-value, the binomial
    test of a_only against Bin(a_only + b_only, 1/2): p = min(1, 2 P(X <=
    min(a_only, b_only))). Concordant episodes carry no information on the
    difference; p = 1 without discordant ones.
    """
    a, b = np.asarray(success_a, bool), np.asarray(success_b, bool)
    if a.shape != b.shape:
        raise ValueError(f"paired episodes differ in number: {a.shape} and {b.shape}")
    a_only, b_only = int((a & ~b).sum()), int((b & ~a).sum())
    n, k = a_only + b_only, min(a_only, b_only)
    tail = sum(math.comb(n, i) for i in range(k + 1))  # exact integers: no underflow at thousands of episodes
    return a_only, b_only, min(1.0, 2 * tail / 2**n)


def paired_bootstrap(
    x_a, x_b, resamples: int = 10_000, seed: int = 0, level: float = 0.95
) -> tuple[float, float, float]:
    """(mean, lower, upper) of the per-episode difference ``x_a - x_b``: its
    mean and the percentile interval of that mean over ``resamples``
    resamplings of the episodes with replacement (fixed ``seed``, so a
    report is reproducible). The pairing is kept: an episode is resampled
    with both agents' results."""
    d = np.asarray(x_a, np.float64) - np.asarray(x_b, np.float64)
    if d.ndim != 1 or d.size == 0:
        raise ValueError(f"paired bootstrap needs a non-empty 1-D difference, got shape {d.shape}")
    rng = np.random.default_rng(seed)
    means = np.concatenate(
        [d[rng.integers(0, d.size, (min(1000, resamples - i), d.size))].mean(1) for i in range(0, resamples, 1000)]
    )
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(means, [tail, 100 - tail])
    return float(d.mean()), float(lo), float(hi)


def field_at(
    field: jnp.ndarray, xy: jnp.ndarray, origin_xy: tuple[float, float], cell_size_m: float, search_cells: int = 2
) -> jnp.ndarray:
    """float32[] the distance field float32[H, W] at the world point xy[2]; vmap for batches.

    The smallest value within ``search_cells`` cells of the point's cell: the
    base's centre may stand in a cell that rasterisation marked blocked
    (it touches a wall), and the nearest navigable cell is where it is.
    +inf off the grid or with no navigable cell near.
    """
    col = jnp.floor((xy[0] - origin_xy[0]) / cell_size_m).astype(jnp.int32)
    row = jnp.floor((xy[1] - origin_xy[1]) / cell_size_m).astype(jnp.int32)
    h, w = field.shape
    offs = jnp.arange(-search_cells, search_cells + 1)
    rr, cc = row + offs[:, None], col + offs[None, :]
    inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
    vals = jnp.where(inside, field[jnp.clip(rr, 0, h - 1), jnp.clip(cc, 0, w - 1)], jnp.inf)
    return jnp.min(vals)
