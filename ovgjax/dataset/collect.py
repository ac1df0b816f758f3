"""Collect OVGs: the rollout with a collecting policy acting.

Data collection is the project's one rollout (``ovgjax.rollout``) with
a policy growing an OVG -- the shortest-path oracle (graphs along shortest
paths) or an OVG agent exploring on its own (random subgoals or OVG-Nav with
a trained model: long graphs with backtracking, the graphs an agent sees),
mixed per episode in chosen proportions. The labels always come from the
oracle's geodesic fields. Nothing here steps an episode itself.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.config import ACTIONS
from ovgjax.dataset.snapshots import TrajectoryStore, concat, from_ovgs
from ovgjax.nav.oracle import OracleInputs, make_oracle_policy
from ovgjax.nav.ovgnav import NavInputs, make_ovgnav_policy
from ovgjax.nav.values import random_values
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.features import make_encoder, object_value_labels
from ovgjax.perception.text import TextTable
from ovgjax.rollout import Policy, agent_steps, field_shape, fit_boxes, make_rollout, run_batches
from ovgjax.scene.episodes import Episode, PreparedHouse
from ovgjax.sim.env import SimConfig, make_sim

POLICIES = ("oracle", "random", "ovgnav")
"""The policies that can collect: the shortest-path oracle, OVG-Nav with
random values (random subgoals), and OVG-Nav with a trained OVGNet."""


def history_size(spec: OVGSpec) -> int:
    """Superseded-value records a collecting OVG keeps (``OVGSpec.history``
    if set, else 8 per node: a revisit rewrites 12, a candidate seen again 1)."""
    return spec.history or 8 * spec.max_nodes


def collecting_policy(
    name: str, transform, table: TextTable, cfg: SimConfig, spec: OVGSpec, value_fn=None
) -> tuple[Policy, Callable]:
    """(policy, make_inputs(goals int32[B], starts, fields)) of a collecting policy.

    ``value_fn`` is OVGNet's (``ovgjax.nav.values.ovgnet_values``), needed by
    ``ovgnav`` alone.
    """
    encoder = make_encoder(table)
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


def make_collector(
    transform,
    table: TextTable,
    cfg: SimConfig,
    spec: OVGSpec,
    max_steps: int,
    batch: int,
    shape: tuple[int, int],
    seed: int = 0,
    policy: str = "oracle",
    value_fn=None,
    decide_share: float | None = None,
):
    """``collect(episodes, houses, progress=None, deadline=None) -> (store, n_done, counts)``:
    the OVGs ``policy`` grows (``POLICIES``), labelled by the oracle's
    geodesic fields, with a snapshot at every decision; ``batch`` episodes
    per rollout, compiled once (fields padded to ``shape``) for every call.

    ``deadline`` (a ``time.perf_counter()`` value) stops before the next batch
    once passed; ``n_done`` episodes (a prefix of ``episodes``) were
    collected; ``counts`` adds up :func:`ovgjax.dataset.from_ovgs`' counts,
    the graphs that filled up (``node_overflow``) and the agent steps of the
    collected episodes, each up to its stop (``env_steps``), and the steps
    they waited for a decision slot (``waits``; ``decide_share`` runs the
    exploring policies gated, ``make_rollout``).
    """
    sim = make_sim(cfg)
    t = transform
    spec = dataclasses.replace(spec, history=history_size(spec))
    acting, make_inputs = collecting_policy(policy, transform, table, cfg, spec, value_fn)
    run = make_rollout(
        sim, acting, max_steps, trace=lambda obs, ps: (ps.decisions, ps.ovg.current), decide_share=decide_share
    )
    labels_fn = jax.jit(jax.vmap(lambda o, f, s: object_value_labels(o, f, t.origin_xy, t.cell_size_m, s)))
    source = POLICIES.index(policy)

    def collect(
        episodes: list[Episode], houses: dict[int, PreparedHouse], progress=None, deadline: float | None = None
    ) -> tuple[TrajectoryStore, int, dict]:
        counts = {"taken": 0, "dropped": 0, "overflowed": 0, "node_overflow": 0, "env_steps": 0, "waits": 0}
        stores, done = [], 0
        goals_of = lambda eps: jnp.array([e.goal_category for e in eps], jnp.int32)
        inputs = lambda eps, starts, fields, rows: make_inputs(goals_of(eps), starts, fields)
        for part in run_batches(run, episodes, houses, cfg, inputs, batch, shape, seed=seed):
            out, n = part.out, part.count
            ovgs = out.policy_state.ovg
            goals = goals_of(part.episodes)
            values, known = labels_fn(ovgs, part.fields, part.starts)
            decisions, current = (np.asarray(x)[:, :n] for x in out.trace)
            store, c = from_ovgs(
                jax.tree_util.tree_map(lambda x: np.asarray(x)[:n], ovgs),
                np.asarray(values)[:n],
                np.asarray(known)[:n],
                np.asarray(goals)[:n],
                decision_steps(decisions),
                current,
                source,
                np.array([e.house_seed for e in part.episodes], np.int32)[:n],
            )
            stores.append(store)
            for name in ("taken", "dropped", "overflowed"):
                counts[name] += c[name]
            counts["node_overflow"] += int((np.asarray(ovgs.overflow)[:n] > 0).sum())
            # Agent steps of the real episodes, each up to its stop (as ovgjax eval counts them).
            waits = np.asarray(out.waits)[:n]
            counts["env_steps"] += int(agent_steps(np.asarray(out.stop_step)[:n], waits, max_steps).sum())
            counts["waits"] += int(waits.sum())
            done = part.start + n
            if progress:
                progress(done, len(episodes))
            if deadline is not None and done < len(episodes) and time.perf_counter() > deadline:
                break
        return concat(stores), done, counts

    return collect


def fitted_collector(
    episodes: list[Episode],
    houses: dict[int, PreparedHouse],
    table: TextTable,
    cfg: SimConfig,
    spec: OVGSpec,
    max_steps: int,
    batch: int,
    seed: int = 0,
    policy: str = "oracle",
    value_fn=None,
    decide_share: float | None = None,
):
    """:func:`make_collector` with box slots, field shape and grid transform
    fitted to every house of ``episodes`` (pass all the splits that will be
    collected, so that one compile serves them all)."""
    t = houses[episodes[0].house_seed].grids.transform
    return make_collector(
        t,
        table,
        fit_boxes(cfg, episodes, houses),
        spec,
        max_steps,
        batch,
        field_shape(episodes, houses),
        seed,
        policy,
        value_fn,
        decide_share,
    )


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


def step_budget(episodes, cap: int) -> int:
    """Rollout steps that cover the longest episode of the oracle: its path
    in forward steps, 60% more for turns and detours, plus a margin."""
    longest = max(e.geodesic_distance_m for e in episodes)
    return min(cap, int(math.ceil(1.6 * longest / ACTIONS.forward_m)) + 24)


def parse_mix(text: str) -> dict[str, float]:
    """``"oracle:0.5,ovgnav:0.5"`` -> {policy: share}; shares must be positive
    (a lone name means share 1); they are normalised to sum to 1."""
    mix: dict[str, float] = {}
    for part in (p.strip() for p in text.split(",") if p.strip()):
        name, _, share = part.partition(":")
        if name not in POLICIES:
            raise ValueError(f"unknown policy {name!r} in --policy {text!r}; choose from {', '.join(POLICIES)}")
        try:
            value = float(share) if share else 1.0
        except ValueError:
            raise ValueError(f"--policy {text!r}: the share of {name!r} is not a number ({share!r})") from None
        if not math.isfinite(value) or value <= 0:
            raise ValueError(f"--policy {text!r}: the share of {name!r} must be a positive number, got {share!r}")
        mix[name] = mix.get(name, 0.0) + value
    if not mix:
        raise ValueError(f"--policy {text!r} names no policy")
    total = sum(mix.values())
    return {k: v / total for k, v in mix.items()}


def label_stats(store) -> dict:
    """Label hygiene of a store's final OVGs: the share of valid nodes whose
    value fell back to 0 (no navigable cell within the snap radius) and the
    distribution of |v_i - v_k| over edges between labelled nodes."""
    valid = np.asarray(store.node_time) >= 0
    known = np.asarray(store.known)
    v = np.asarray(store.values)
    edges = np.asarray(store.edges) > 0
    both = edges & known[:, :, None] & known[:, None, :]
    upper = np.triu(np.ones(both.shape[1:], bool), 1)[None]  # each undirected edge once
    dv = np.abs(v[:, :, None] - v[:, None, :])[upper & both]
    q = (np.percentile(dv, [50, 90, 99]).tolist() + [float(dv.max())]) if dv.size else [0.0] * 4
    return {
        "nodes": int(valid.sum()),
        "fallback_share": float((valid & ~known).sum() / max(valid.sum(), 1)),
        "edges": int(dv.size),
        "abs_dv_p50": q[0],
        "abs_dv_p90": q[1],
        "abs_dv_p99": q[2],
        "abs_dv_max": q[3],
    }
