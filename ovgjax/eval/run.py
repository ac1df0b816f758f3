"""Run an episode set through the rollout, a batch at a time.

:func:`run_episodes` feeds batches of episodes (fixed batch shape: one
compile) to the project's one rollout with any policy and returns the
per-episode results that :mod:`ovgjax.eval.stats` scores;
:func:`keep_ovg_agent` is what an OVG agent's episodes keep beside them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from ovgjax.eval.metrics import field_at
from ovgjax.rollout import field_shape, make_rollout, run_batches
from ovgjax.scene.episodes import Episode, PreparedHouse
from ovgjax.sim.env import SimConfig, make_sim


def run_episodes(
    episodes: list[Episode],
    houses: dict[int, PreparedHouse],
    cfg: SimConfig,
    make_policy: Callable[[Any], Any],
    make_inputs: Callable[[list[Episode], Any, Any], Any],
    max_steps: int,
    batch: int,
    noise: float = 0.0,
    seed: int = 0,
    pose_estimator=None,
    keep: Callable[[Any], dict] | None = None,
    trace=None,
    progress=None,
    shape: tuple[int, int] | None = None,
    each_batch: Callable[[dict[str, np.ndarray]], None] | None = None,
    decide_share: float | None = None,
) -> dict[str, np.ndarray]:
    """Per-episode results of ``episodes`` run with one policy.

    Args:
      make_policy: ``transform -> Policy`` (the grid transform of the fields);
      make_inputs: ``(episodes, starts, fields, rows) -> policy inputs`` of a
        batch, ``rows`` int[B] the batch's indices into ``episodes`` (the
        padding repeats the last);
      noise: actuation and depth noise multiplier (0 = clean);
      pose_estimator: passed to the rollout (None = ground-truth pose);
      keep: ``RolloutOutput -> {name: array[B, ...]}`` extra per-episode
        outputs to keep (trajectories for pictures and recordings);
      trace: passed to the rollout (per-step records for ``keep`` to read);
      shape: the geodesic-field shape of every batch (default: all of
        ``episodes``' houses), so that one compile serves every batch;
      each_batch: called after every batch with the results of the episodes
        run so far (the same dict as the return value, for a prefix);
      decide_share: run the policy gated (``make_rollout``; None: ungated).

    Returns:
      dict of arrays over episodes: called_stop, final_dist_m, shortest_m,
      travelled_m, stop_step, waits (steps spent waiting for a decision
      slot), goal, odometry_moves and odometry_fallbacks (frame pairs the
      pose estimator estimated, and fell back on, where it counts them),
      plus what ``keep`` returns.
    """
    sim = make_sim(cfg)
    t = houses[episodes[0].house_seed].grids.transform
    run = make_rollout(
        sim, make_policy(t), max_steps, pose_estimator=pose_estimator, trace=trace, decide_share=decide_share
    )
    shape = shape or field_shape(episodes, houses)
    dist_at = jax.jit(jax.vmap(lambda f, xy: field_at(f, xy, t.origin_xy, t.cell_size_m)))
    parts: list[dict[str, np.ndarray]] = []
    for part in run_batches(run, episodes, houses, cfg, make_inputs, batch, shape, noise=noise, seed=seed):
        out, n = part.out, part.count
        res = {
            "called_stop": out.stopped,
            "final_dist_m": dist_at(part.fields, out.final.pose[:, :2]),
            "travelled_m": out.travelled_m,
            "stop_step": out.stop_step,
            "waits": out.waits,
        }
        if out.odometry is not None:
            res["odometry_moves"], res["odometry_fallbacks"] = out.odometry
        if keep is not None:
            res.update(keep(out))
        parts.append({name: np.asarray(v)[:n] for name, v in res.items()})
        if progress:
            progress(part.start + n, len(episodes))
        if each_batch is not None and part.start + n < len(episodes):
            each_batch(_merge(parts, episodes))
    merged = _merge(parts, episodes)
    if each_batch is not None:
        each_batch(merged)  # the last batch's call: the results themselves, merged once
    return merged


def _merge(parts: list[dict[str, np.ndarray]], episodes: list[Episode]) -> dict[str, np.ndarray]:
    merged = {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}
    done = episodes[: len(merged["called_stop"])]
    merged["shortest_m"] = np.array([e.geodesic_distance_m for e in done], np.float32)
    merged["goal"] = np.array([e.goal_category for e in done], np.int32)
    return merged


def keep_ovg_agent(out) -> dict[str, Any]:
    """What an OVG agent's episodes keep beyond the metrics: the online
    scores of its decisions and its graph's bookkeeping (``NavState`` and its ``NavRecord``)."""
    ps = out.policy_state
    return {
        "online": ps.record.online,
        "online_targets": ps.record.online_targets,
        "decisions": ps.decisions,
        "nodes": ps.ovg.count,
        "overflow": ps.ovg.overflow,
        "changes": ps.record.changes,
        "sightings": ps.record.sightings,
        "lm_failures": ps.record.lm_failures,
        "boxed": ps.record.boxed,
        "goal_false": ps.record.goal_false,
        "still": ps.record.still,
    }
