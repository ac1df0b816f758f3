"""Collect OVGs: the rollout with a collecting policy acting.

Data collection is the project's one rollout (``ovgjax.eval.rollout``) with
a policy growing an OVG -- the shortest-path oracle (graphs along shortest
paths) or an OVG agent exploring on its own (random subgoals or OVG-Nav with
a trained model: long graphs with backtracking, the graphs an agent sees),
mixed per episode in chosen proportions. The labels always come from the
oracle's geodesic fields. Nothing here steps an episode itself.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.dataset.snapshots import TrajectoryStore, concat, from_ovgs
from ovgjax.eval.rollout import make_rollout
from ovgjax.nav.oracle import OracleInputs, make_oracle_policy
from ovgjax.nav.ovgnav import NavInputs, make_ovgnav_policy
from ovgjax.nav.policy import Policy
from ovgjax.nav.values import random_values
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.features import make_semantic_encoder, object_value_labels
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


POLICIES = ("oracle", "random", "ovgnav")
"""The policies that can collect: the shortest-path oracle, OVG-Nav with
random values (random subgoals), and OVG-Nav with a trained OVGNet."""


def history_size(spec: OVGSpec) -> int:
    """Superseded-value records a collecting OVG keeps (``OVGSpec.history``
    if set, else 8 per node: a revisit rewrites 12, a candidate seen again 1)."""
    return spec.history or 8 * spec.max_nodes


def collecting_policy(name: str, transform, table: TextTable, cfg: SimConfig, spec: OVGSpec,
                      value_fn=None) -> tuple[Policy, Callable]:
    """(policy, make_inputs(goals int32[B], starts, fields)) of a collecting policy.

    ``value_fn`` is OVGNet's (``ovgjax.nav.values.ovgnet_values``), needed by
    ``ovgnav`` alone.
    """
    encoder = make_semantic_encoder(table)
    if name == "oracle":
        t = transform
        policy = make_oracle_policy(t.origin_xy, t.cell_size_m, cfg.camera, encoder, spec)
        return policy, lambda goals, starts, fields: OracleInputs(fields, starts)
    if name not in POLICIES:
        raise ValueError(f"unknown collecting policy {name!r}; choose from {', '.join(POLICIES)}")
    if name == "ovgnav" and value_fn is None:
        raise ValueError("collecting with ovgnav needs a trained OVGNet (a value function)")
    values = random_values() if name == "random" else value_fn
    policy = make_ovgnav_policy(cfg.camera, encoder, values, spec, pano_camera=cfg.panorama_view)
    return policy, lambda goals, starts, fields: NavInputs(goals, starts, fields)


def decision_steps(decisions: np.ndarray) -> np.ndarray:
    """bool[T, B]: the steps at which a policy's decision counter int[T, B] grew."""
    d = np.asarray(decisions)
    return np.diff(np.concatenate([np.zeros_like(d[:1]), d]), axis=0) > 0


def make_collector(transform, table: TextTable, cfg: SimConfig, spec: OVGSpec, max_steps: int, batch: int,
                   shape: tuple[int, int], seed: int = 0, policy: str = "oracle", value_fn=None):
    """``collect(episodes, houses, progress=None, deadline=None) -> (store, n_done, counts)``:
    the OVGs ``policy`` grows (``POLICIES``), labelled by the oracle's
    geodesic fields, with a snapshot at every decision; ``batch`` episodes
    per rollout, compiled once (fields padded to ``shape``) for every call.

    ``deadline`` (a ``time.perf_counter()`` value) stops before the next batch
    once passed; ``n_done`` episodes (a prefix of ``episodes``) were
    collected; ``counts`` adds up :func:`ovgjax.dataset.from_ovgs`' counts.
    """
    sim = make_sim(cfg)
    t = transform
    spec = dataclasses.replace(spec, history=history_size(spec))
    acting, make_inputs = collecting_policy(policy, transform, table, cfg, spec, value_fn)
    run = make_rollout(sim, acting, max_steps, trace=lambda obs, ps: (ps.decisions, ps.ovg.current))
    labels_fn = jax.jit(jax.vmap(lambda o, f, s: object_value_labels(o, f, t.origin_xy, t.cell_size_m, s)))
    source = POLICIES.index(policy)

    def collect(episodes: list[Episode], houses: dict[int, PreparedHouse], progress=None,
                deadline: float | None = None) -> tuple[TrajectoryStore, int, dict]:
        stores, done, counts = [], 0, {"taken": 0, "dropped": 0, "overflowed": 0, "node_overflow": 0}
        for k in range(0, len(episodes), batch):
            if deadline is not None and stores and time.perf_counter() > deadline:
                break
            chunk = episodes[k : k + batch]
            chunk_full = chunk + [chunk[-1]] * (batch - len(chunk))  # fixed batch shape: one compile
            scenes, starts, fields, _ = batch_inputs(chunk_full, houses, cfg, shape)
            params = SimParams(jnp.zeros(batch), jnp.zeros(batch))
            goals = jnp.array([e.goal_category for e in chunk_full], jnp.int32)
            out = run(scenes, starts, params, make_inputs(goals, starts, fields), jax.random.key(seed + k))
            ovgs = out.policy_state.ovg
            values, known = labels_fn(ovgs, fields, starts)
            n = len(chunk)
            decisions, current = (np.asarray(x)[:, :n] for x in out.trace)
            store, c = from_ovgs(jax.tree_util.tree_map(lambda x: np.asarray(x)[:n], ovgs), np.asarray(values)[:n],
                                 np.asarray(known)[:n], np.asarray(goals)[:n], decision_steps(decisions), current,
                                 source)
            stores.append(store)
            for name in ("taken", "dropped", "overflowed"):
                counts[name] += c[name]
            counts["node_overflow"] += int((np.asarray(ovgs.overflow)[:n] > 0).sum())
            done = k + n
            if progress:
                progress(done, len(episodes))
        return concat(stores), done, counts

    return collect


def fitted_collector(episodes: list[Episode], houses: dict[int, PreparedHouse], table: TextTable, cfg: SimConfig,
                     spec: OVGSpec, max_steps: int, batch: int, seed: int = 0, policy: str = "oracle",
                     value_fn=None):
    """:func:`make_collector` with box slots, field shape and grid transform
    fitted to every house of ``episodes`` (pass all the splits that will be
    collected, so that one compile serves them all)."""
    t = houses[episodes[0].house_seed].grids.transform
    return make_collector(t, table, fit_boxes(cfg, episodes, houses), spec, max_steps, batch,
                          field_shape(episodes, houses), seed, policy, value_fn)


def assign_policies(n: int, mix: dict[str, float], seed: int = 0) -> np.ndarray:
    """int[n]: the index in ``POLICIES`` of the policy that collects each of
    ``n`` episodes, in the proportions ``mix`` (shares that sum to 1; each
    policy gets its share rounded by largest remainder), shuffled by ``seed``
    so that every policy sees every kind of episode."""
    names = list(mix)
    share = np.array([mix[k] for k in names], float)
    exact = share / share.sum() * n
    count = np.floor(exact).astype(int)
    for i in np.argsort(-(exact - count))[: n - count.sum()]:
        count[i] += 1
    labels = np.concatenate([np.full(c, POLICIES.index(k)) for k, c in zip(names, count)]).astype(int)
    return np.random.default_rng(seed).permutation(labels)
