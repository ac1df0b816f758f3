"""Value functions: what an OVG agent asks at each decision.

A value function maps ``(ovg, inputs, key)`` to float32[N], one value per
node; the agent heads for the candidate with the highest one. OVGNet is the
method; the others are the baselines and bounds of the evaluation (paper
Table III): random values, the oracle's true object values, and OVGNet
trained without visual or without commonsense input (the same function with
a model trained with those switches). Beside them, the baselines that
isolate what learned values add: each feature-free rule of
``ovgjax.ovg.ranking`` as a value (farthest from the start, newest,
nearest, least observed), and *committed* random values, drawn once per
node and kept for the episode, so the agent commits to a target as a
learned model does instead of changing it at every decision.

The semantic bounds read what the house knows at room level and never the
geodesic field: the *room oracle* values a candidate 1 where its room holds
the goal (ties broken by the prior), the *prior oracle* values it by the
training houses' share of the goal's instances in its room's type. Both
commit: ties within a room are broken by a per-node draw kept for the
episode, as the committed random agent's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.geometry import nearest_rect, start_frame_to_world
from ovgjax.model import ovgnet
from ovgjax.model.ovgnet import GraphBatch, OVGNetConfig
from ovgjax.ovg.graph import OVG
from ovgjax.ovg.ranking import RULES, rule_scores
from ovgjax.perception.features import GoalTables, commonsense_score, info_feature, object_value_labels

ValueFn = Callable[[OVG, object, jax.Array], jax.Array]


def graph_batch(ovg: OVG, goals: GoalTables, goal: jax.Array) -> GraphBatch:
    """The live OVG as OVGNet's input (a batch of one), built exactly as the
    training snapshots are (``ovgjax.dataset.snapshot_batch``)."""
    n = ovg.pos.shape[0]
    visual = jnp.where(ovg.observed[..., None], ovg.feat, 0.0).reshape(1, n, -1)
    psi = commonsense_score(ovg, goals, goal)
    mu = jnp.where(ovg.valid[:, None], info_feature(ovg, goals, goal), 0.0)
    return GraphBatch(visual=visual, psi=psi[None], mu=mu[None], edges=ovg.edges[None], valid=ovg.valid[None])


def ovgnet_values(params: dict, cfg: OVGNetConfig, goals: GoalTables) -> ValueFn:
    """OVGNet's predicted object values."""

    def values(ovg: OVG, inputs, key: jax.Array) -> jax.Array:
        return ovgnet.apply(params, graph_batch(ovg, goals, inputs.goal), cfg)[0]

    return values


def random_values() -> ValueFn:
    """Uniform random values: a random candidate each decision (Table III row 1)."""

    def values(ovg: OVG, inputs, key: jax.Array) -> jax.Array:
        return jax.random.uniform(key, ovg.valid.shape)

    return values


def oracle_values(origin_xy: tuple[float, float], cell_size_m: float) -> ValueFn:
    """The true object values from the goal's geodesic field (an upper bound)."""

    def values(ovg: OVG, inputs, key: jax.Array) -> jax.Array:
        return object_value_labels(ovg, inputs.field, origin_xy, cell_size_m, inputs.start)[0]

    return values


def rule_values(rule: str) -> ValueFn:
    """A feature-free rule's score as the value (``ovgjax.ovg.ranking.rule_scores``;
    ties broken at random at each decision)."""
    if rule not in RULES or rule == "random":
        raise ValueError(f"unknown rule {rule!r}; choose from {', '.join(r for r in RULES if r != 'random')}")
    i = RULES.index(rule)

    def values(ovg: OVG, inputs, key: jax.Array) -> jax.Array:
        return rule_scores(ovg.pos, ovg.node_time, ovg.observed.sum(-1).astype(jnp.int32), ovg.current, key)[i]

    return values


def committed_random_values() -> ValueFn:
    """Random values drawn once per node and kept for the episode: node i's
    value is a uniform draw keyed by the episode (its start pose and goal)
    and i, the same at every decision."""

    def values(ovg: OVG, inputs, key: jax.Array) -> jax.Array:
        bits = jax.lax.bitcast_convert_type(jnp.asarray(inputs.start, jnp.float32), jnp.uint32)
        episode = jax.random.key(0)
        for b in (*bits, jnp.asarray(inputs.goal, jnp.uint32)):
            episode = jax.random.fold_in(episode, b)
        n = ovg.valid.shape[0]
        return jax.vmap(lambda i: jax.random.uniform(jax.random.fold_in(episode, i)))(jnp.arange(n))

    return values


class RoomInputs(NamedTuple):
    """What a room-level bound knows of one episode's house (padded to R rooms).

    Attributes:
      rect: float32[R, 4] each room's (x0, y0, x1, y1), world metres.
      valid: bool[R] False for padding.
      holds: float32[R] 1 where the room holds an instance of the goal that
        has a success region, else 0.
      share: float32[R] the training houses' share of the goal's instances in
        the room's type (``ovgjax.scene.house.room_shares``).
      doors: float32[R] doors to pass from the room to the nearest room that
        holds the goal (0 there; R where none is reached, and for padding):
        the floor plan's door graph, never a distance in metres.
    """

    rect: jax.Array
    valid: jax.Array
    holds: jax.Array
    share: jax.Array
    doors: jax.Array | None = None


# Room bound kinds (agent name -> value read from RoomInputs).
ROOM_BOUNDS = ("room-oracle", "prior-oracle", "room-path-oracle")
# The committed tie-break's scale: below any difference of shares that matters.
_TIE_SCALE = 1e-4


def node_rooms(pos_world: jax.Array, rooms: RoomInputs) -> jax.Array:
    """int32[N]: the room of each point (float32[N, 2], world): the room whose
    rectangle holds it, else the nearest (a point in a wall or a doorway)."""
    return nearest_rect(pos_world, rooms.rect, rooms.valid).astype(jnp.int32)


def room_bound_values(kind: str) -> ValueFn:
    """A room-level bound as a value function (``inputs.rooms``: RoomInputs):
    ``room-oracle`` values a node holds + share / 2 of its room (1 or more
    where the room holds the goal), ``prior-oracle`` the share alone,
    ``room-path-oracle`` 1 / (1 + doors) + share / 100 (it knows the floor
    plan: a candidate one door from a goal room is worth more than one
    three doors away); each adds the committed random draw at a scale of
    1e-4 to break ties for the whole episode."""
    if kind not in ROOM_BOUNDS:
        raise ValueError(f"unknown room bound {kind!r}; choose from {', '.join(ROOM_BOUNDS)}")
    tie = committed_random_values()

    def values(ovg: OVG, inputs, key: jax.Array) -> jax.Array:
        rooms = inputs.rooms
        room = node_rooms(start_frame_to_world(ovg.pos, inputs.start), rooms)
        if kind == "prior-oracle":
            base = rooms.share[room]
        elif kind == "room-oracle":
            base = rooms.holds[room] + 0.5 * rooms.share[room]
        else:
            base = 1.0 / (1.0 + rooms.doors[room]) + 0.01 * rooms.share[room]
        return base + _TIE_SCALE * tie(ovg, inputs, key)

    return values
