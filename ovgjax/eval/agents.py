"""The agents of an evaluation: which value function each OVG agent uses,
and how several agents share one compiled program.

Every OVG agent is OVG-Nav with a different value function (OVGNet with its
model folders, random values, the oracle's true values); the frontier
explorer is a policy of its own. :func:`make_agents` builds one policy for a
group of OVG agents that run side by side on the same episodes, each
environment taking its own agent's (and model's) values.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.nav.values import ROOM_BOUNDS
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.detector import DetectorSpec
from ovgjax.perception.features import goal_tables, make_encoder

# The feature-free rules as agents (agent name -> ``ovgjax.ovg.ranking`` rule).
RULE_AGENTS = {"farthest": "farthest", "newest": "newest", "nearest": "nearest", "least-observed": "least_observed"}
# The room-level bounds: they read each house's rooms and the training houses' prior (RoomKnowledge).
ROOM_AGENTS = ROOM_BOUNDS
# The agents that need no trained model.
NO_MODEL = ("random", "committed-random", *RULE_AGENTS, "oracle", *ROOM_AGENTS, "frontier")
AGENTS = ("ovgnav", "random", "committed-random", *RULE_AGENTS, "oracle", *ROOM_AGENTS)
AGENTS += ("commonsense-only", "visual-only", "frontier")


def model_folders(models: dict[str, str | None], agent: str) -> list[str | None]:
    """The model folders of an agent (comma-separated in its flag: training
    seeds, pooled over the episodes; a folder of ``ovgjax train --seeds``,
    which holds ``seed-<s>/`` models and no model of its own, stands for its
    seeds in order); [None] for the agents without one."""
    folders = models.get(agent)
    if agent in NO_MODEL or folders is None:
        return [None]
    out = []
    # A folder whose own name holds commas is one folder, not several.
    for f in [folders] if Path(folders).is_dir() else (f.strip() for f in folders.split(",")):
        if not f:
            continue
        seeds = sorted(Path(f).glob("seed-*/model.json"), key=lambda p: _seed_of(p.parent.name))
        if seeds and not (Path(f) / "model.json").is_file():
            out += [str(p.parent) for p in seeds]
        else:
            out.append(f)
    return out


def _seed_of(name: str) -> tuple[int, str]:
    tail = name.removeprefix("seed-")
    return (int(tail), "") if tail.lstrip("-").isdigit() else (1 << 30, tail)


def parse_variants(specs: list[str], taken: list[str]) -> dict[str, str]:
    """``NAME=MODELS`` flags (more OVG-Nav agents, each with its own models)
    as {name: models}; raises ValueError naming the bad one."""
    out = {}
    for spec in specs:
        name, sep, folders = spec.partition("=")
        name = name.strip()
        if not sep or not name or not folders.strip():
            raise ValueError(f"--variant takes NAME=MODELS, got {spec!r}")
        if not all(c.isalnum() or c in "-_" for c in name):
            raise ValueError(f"--variant name {name!r}: use letters, digits, '-' and '_'")
        if name in AGENTS or name in out or name in taken:
            raise ValueError(f"--variant name {name!r} is taken (agents: {', '.join(AGENTS)})")
        out[name] = folders.strip()
    return out


def _value_fns(agent: str, models: dict[str, str | None], goals, transform) -> list:
    """One value function per model of ``agent`` (one for random and oracle)."""
    from ovgjax.model.io import load_model
    from ovgjax.nav.values import (
        committed_random_values,
        oracle_values,
        ovgnet_values,
        random_values,
        room_bound_values,
        rule_values,
    )

    if agent == "random":
        return [random_values()]
    if agent == "committed-random":
        return [committed_random_values()]
    if agent in RULE_AGENTS:
        return [rule_values(RULE_AGENTS[agent])]
    if agent == "oracle":
        return [oracle_values(transform.origin_xy, transform.cell_size_m)]
    if agent in ROOM_AGENTS:
        return [room_bound_values(agent)]
    fns = []
    for folder in model_folders(models, agent):
        if folder is None:
            raise SystemExit(f"ovgjax eval: agent {agent!r} needs a trained model (see --help)")
        try:
            params, cfg = load_model(folder)
        except ValueError as err:
            raise SystemExit(f"ovgjax eval: {err}") from err
        wrong = {"commonsense-only": cfg.use_visual, "visual-only": cfg.use_commonsense}.get(agent, False)
        if wrong:
            flag = "--no-visual" if agent == "commonsense-only" else "--no-commonsense"
            raise SystemExit(
                f"ovgjax eval: {folder}: the {agent} agent needs a model trained with {flag} "
                f"(this one uses visual features: {cfg.use_visual}, commonsense: {cfg.use_commonsense})"
            )
        fns.append(ovgnet_values(params, cfg, goals))
    return fns


class AgentInputs(NamedTuple):
    """NavInputs plus member int32[], the value function of the episode's
    agent and model in its group (one compiled program runs several value
    functions side by side), and rooms (``ovgjax.nav.values.RoomInputs``,
    only in a group with a room-level bound; else None)."""

    goal: jax.Array
    start: jax.Array
    field: jax.Array
    member: jax.Array
    rooms: object = None


class RoomKnowledge(NamedTuple):
    """What the room-level bounds may know: houses {seed: PreparedHouse} (each
    episode's rooms and which hold its goal) and prior float[G, T], the
    training houses' share of each goal category's instances in each room
    type (``ovgjax.scene.house.room_shares``)."""

    houses: dict
    prior: np.ndarray


def room_inputs(episodes, knowledge: RoomKnowledge, slots: int):
    """``RoomInputs`` of a batch of episodes, each house's rooms padded to ``slots``."""
    from ovgjax.nav.values import RoomInputs
    from ovgjax.scene.stats import goal_rooms
    from ovgjax.scene.vocab import ROOM_TYPES

    b = len(episodes)
    rect = np.zeros((b, slots, 4), np.float32)
    valid = np.zeros((b, slots), bool)
    holds = np.zeros((b, slots), np.float32)
    share = np.zeros((b, slots), np.float32)
    doors = np.full((b, slots), slots, np.float32)
    for i, e in enumerate(episodes):
        prep = knowledge.houses[e.house_seed]
        rooms = prep.house.rooms
        if len(rooms) > slots:
            raise ValueError(f"house {e.house_seed} has {len(rooms)} rooms, more than the {slots} room slots")
        for r, room in enumerate(rooms):
            rect[i, r] = room.rect
            valid[i, r] = True
            if room.room_type in ROOM_TYPES:
                share[i, r] = knowledge.prior[e.goal_category, ROOM_TYPES.index(room.room_type)]
        for r in goal_rooms(prep, e.goal_category)[0]:
            if 0 <= r < len(rooms):
                holds[i, r] = 1.0
        doors[i, : len(rooms)] = door_hops(len(rooms), [d.rooms for d in prep.house.doors], holds[i, : len(rooms)] > 0)
    return RoomInputs(*(jnp.asarray(a) for a in (rect, valid, holds, share, doors)))


def door_hops(n_rooms: int, doors: list[tuple[int, int]], goal: np.ndarray) -> np.ndarray:
    """float32[n_rooms]: doors from each room to the nearest room where
    ``goal`` (bool[n_rooms]) holds, breadth first over the door graph
    (``n_rooms`` where no such room is reached)."""
    hops = np.where(goal, 0, n_rooms).astype(np.float32)
    frontier = list(np.flatnonzero(goal))
    while frontier:
        nxt = []
        for r in frontier:
            for a, b in doors:
                other = b if a == r else a if b == r else None
                if other is not None and 0 <= other < n_rooms and hops[other] > hops[r] + 1:
                    hops[other] = hops[r] + 1
                    nxt.append(other)
        frontier = nxt
    return hops


def training_prior(preset, workers: int = 1) -> np.ndarray:
    """float[G, T]: the share of each goal category's instances in each room
    type over ``preset``'s training houses (what the prior oracle may know),
    the houses generated in ``workers`` processes; kept for the process, so
    a command that asks twice generates them once."""
    from ovgjax.scene.episodes import generate_houses, house_seeds
    from ovgjax.scene.house import room_shares

    key = (preset.house, tuple(house_seeds(preset, "train")))
    if key not in _PRIORS:
        _PRIORS[key] = room_shares(generate_houses(list(key[1]), preset.house, workers))
    return _PRIORS[key].copy()


_PRIORS: dict = {}


def make_agents(
    group: list[str],
    cfg,
    table,
    spec: OVGSpec,
    models: dict[str, str | None],
    detector: DetectorSpec = DetectorSpec(),
    rooms: RoomKnowledge | None = None,
):
    """``(make_policy(transform), make_inputs(episodes, starts, fields, rows))``
    of a group of agents run as one program over jobs laid out episode by
    episode: row r belongs to agent ``r % len(group)``, so every batch holds
    all the agents on the same episodes; an agent with k models (training
    seeds) runs episode e with model ``e % k``. The OVG agents differ only in
    their value function, so each environment computes every member's values
    and takes its own (OVGNet is ~3% of a GPU step); the frontier explorer is
    a different policy and runs alone. Every agent uses ``detector``; the
    room-level bounds need ``rooms`` (ValueError without it)."""
    from ovgjax.nav.ovgnav import make_ovgnav_policy

    encoder = make_encoder(table)
    goals = goal_tables(table)
    counts = np.array([len(model_folders(models, a)) for a in group])
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
    bounds = [a for a in group if a in ROOM_AGENTS]
    if bounds and rooms is None:
        raise ValueError(f"agents {bounds} need the houses' rooms and the training prior (rooms=RoomKnowledge)")
    # One slot count for every batch (one compile): the most rooms of any house, rounded up to 8.
    slots = -(-max((len(p.house.rooms) for p in rooms.houses.values()), default=1) // 8) * 8 if bounds else 0

    def inputs(episodes, starts, fields, rows):
        rows = np.asarray(rows)
        agent, episode = rows % len(group), rows // len(group)
        member = offsets[agent] + episode % counts[agent]
        return AgentInputs(
            jnp.array([e.goal_category for e in episodes], jnp.int32),
            starts,
            fields,
            jnp.asarray(member, jnp.int32),
            room_inputs(episodes, rooms, slots) if bounds else None,
        )

    if "frontier" in group:
        if group != ["frontier"]:
            raise ValueError(f"the frontier explorer runs in a group of its own, not with {group}")
        from ovgjax.nav.frontier import make_frontier_policy

        return (lambda t: make_frontier_policy(cfg.camera, detector=detector)), inputs

    def policy(t):
        fns = [f for agent in group for f in _value_fns(agent, models, goals, t)]

        def each_members_own(ovg, inputs, key):
            return jnp.stack([f(ovg, inputs, key) for f in fns])[inputs.member]

        values = fns[0] if len(fns) == 1 else each_members_own
        return make_ovgnav_policy(
            cfg.camera,
            encoder,
            values,
            spec,
            detector=detector,
            pano_camera=cfg.panorama_view,
            label_grid=(t.origin_xy, t.cell_size_m),
        )

    return policy, inputs


def per_agent(res: dict[str, np.ndarray], group_size: int, episodes: int) -> list[dict[str, np.ndarray]]:
    """Each agent's results on the first ``episodes`` episodes of a group's
    episode-major jobs (agent i has rows i, i + G, i + 2G, ...)."""
    return [{k: v[: episodes * group_size][i::group_size] for k, v in res.items()} for i in range(group_size)]


def agent_groups(agents: list[str]) -> list[list[str]]:
    """The programs an evaluation compiles: every OVG agent together, the
    frontier explorer alone."""
    ovg = [a for a in agents if a != "frontier"]
    return ([ovg] if ovg else []) + ([["frontier"]] if "frontier" in agents else [])
