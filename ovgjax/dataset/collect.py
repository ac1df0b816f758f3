"""Collect OVGs along shortest paths: the rollout with the oracle acting.

Data collection is the project's one rollout (``ovgjax.eval.rollout``) with
the shortest-path oracle policy growing an OVG; nothing here steps an episode
itself.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.dataset.snapshots import TrajectoryStore, concat, from_ovgs
from ovgjax.eval.rollout import make_rollout
from ovgjax.nav.oracle import OracleInputs, make_oracle_policy
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.features import make_semantic_encoder, object_values
from ovgjax.perception.text import TextTable
from ovgjax.scene.arrays import scene_arrays
from ovgjax.scene.episodes import Episode, PreparedHouse
from ovgjax.sim.env import SimConfig, SimParams, load_scenes, make_sim, start_poses


def fit_boxes(cfg: SimConfig, episodes: list[Episode], houses: dict[int, PreparedHouse]) -> SimConfig:
    """``cfg`` with box slots for the largest house of ``episodes`` (rounded to the
    render chunk): every ray tests every slot, so unused ones cost as much."""
    most = max(len(houses[e.house_seed].house.boxes) for e in episodes)
    return dataclasses.replace(cfg, max_boxes=-(-most // cfg.render_chunk) * cfg.render_chunk)


def field_shape(episodes: list[Episode], houses: dict[int, PreparedHouse]) -> tuple[int, int]:
    """The geodesic-field shape that holds every house of ``episodes``: pad
    every batch to it and one compiled rollout serves them all."""
    shapes = [houses[e.house_seed].grids.navigable.shape for e in episodes]
    return max(s[0] for s in shapes), max(s[1] for s in shapes)


def batch_inputs(episodes: list[Episode], houses: dict[int, PreparedHouse], cfg: SimConfig,
                 shape: tuple[int, int] | None = None):
    """(scenes, starts float32[B, 3], fields float32[B, H, W], grid transform) of
    a batch of episodes; fields are padded with +inf to ``shape`` (default:
    the batch's own largest house)."""
    h, w = shape or field_shape(episodes, houses)
    t = houses[episodes[0].house_seed].grids.transform
    if any(houses[e.house_seed].grids.transform.origin_xy != t.origin_xy for e in episodes):
        raise ValueError("houses of one batch must share the grid origin")
    fields = np.full((len(episodes), h, w), np.inf, np.float32)
    for i, e in enumerate(episodes):
        f = houses[e.house_seed].fields.field(e.goal_category)
        if f.shape[0] > h or f.shape[1] > w:
            raise ValueError(f"house {e.house_seed}'s field {f.shape} does not fit the padded shape {(h, w)}")
        fields[i, : f.shape[0], : f.shape[1]] = f
    scenes = load_scenes([scene_arrays(houses[e.house_seed].house, cfg.max_boxes) for e in episodes], cfg)
    return scenes, jnp.asarray(start_poses(episodes)), jnp.asarray(fields), t


def make_collector(transform, table: TextTable, cfg: SimConfig, spec: OVGSpec, max_steps: int, batch: int,
                   shape: tuple[int, int], seed: int = 0):
    """``collect(episodes, houses, progress=None, deadline=None) -> (store, n_done)``:
    OVGs grown by the oracle along shortest paths, ``batch`` episodes per
    rollout, compiled once (fields padded to ``shape``) for every call.

    ``deadline`` (a ``time.perf_counter()`` value) stops before the next batch
    once passed; ``n_done`` episodes (a prefix of ``episodes``) were collected.
    """
    sim = make_sim(cfg)
    t = transform
    policy = make_oracle_policy(t.origin_xy, t.cell_size_m, cfg.camera, make_semantic_encoder(table), spec)
    run = make_rollout(sim, policy, max_steps)
    values_fn = jax.jit(jax.vmap(lambda o, f, s: object_values(o, f, t.origin_xy, t.cell_size_m, s)))

    def collect(episodes: list[Episode], houses: dict[int, PreparedHouse], progress=None,
                deadline: float | None = None) -> tuple[TrajectoryStore, int]:
        stores, done = [], 0
        for k in range(0, len(episodes), batch):
            if deadline is not None and stores and time.perf_counter() > deadline:
                break
            chunk = episodes[k : k + batch]
            chunk_full = chunk + [chunk[-1]] * (batch - len(chunk))  # fixed batch shape: one compile
            scenes, starts, fields, _ = batch_inputs(chunk_full, houses, cfg, shape)
            params = SimParams(jnp.zeros(batch), jnp.zeros(batch))
            out = run(scenes, starts, params, OracleInputs(fields, starts), jax.random.key(seed + k))
            ovgs = out.policy_state.ovg
            values = values_fn(ovgs, fields, starts)
            keep = slice(0, len(chunk))
            stores.append(from_ovgs(jax.tree_util.tree_map(lambda x: np.asarray(x)[keep], ovgs),
                                    np.asarray(values)[keep], np.array([e.goal_category for e in chunk])))
            done = k + len(chunk)
            if progress:
                progress(done, len(episodes))
        return concat(stores), done

    return collect


def fitted_collector(episodes: list[Episode], houses: dict[int, PreparedHouse], table: TextTable, cfg: SimConfig,
                     spec: OVGSpec, max_steps: int, batch: int, seed: int = 0):
    """:func:`make_collector` with box slots, field shape and grid transform
    fitted to every house of ``episodes`` (pass all the splits that will be
    collected, so that one compile serves them all)."""
    t = houses[episodes[0].house_seed].grids.transform
    return make_collector(t, table, fit_boxes(cfg, episodes, houses), spec, max_steps, batch,
                          field_shape(episodes, houses), seed)
