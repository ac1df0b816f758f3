"""What a world poses: the structure of a preset's houses and episodes (host, numpy).

:func:`world_stats` measures what decides how hard ObjectNav is in a set of
houses and how much room-level semantics can help: rooms and areas, how
many rooms hold an episode's goal and how many instances it has, how often
the goal is in the start room, how many goal instances sit in rooms whose
type does not favour them, and the start-to-goal distances.
:func:`rooms_saved` is the offline bound: how many rooms an agent that
searches rooms in the prior's order visits fewer than one that searches
them in random order, before it enters a room holding the goal.
"""

from __future__ import annotations

import numpy as np

from ovgjax.config import EPISODE, GOAL_CATEGORIES, GRID
from ovgjax.data import load_table
from ovgjax.geometry import nearest_rect
from ovgjax.scene.episodes import Episode, PreparedHouse
from ovgjax.scene.vocab import ROOM_TYPES


def room_of(house, xy) -> int:
    """Index of the room holding the world point ``xy`` (the nearest room
    where it lies in a wall or a doorway)."""
    return int(nearest_rect(np.array([xy], float), np.array([r.rect for r in house.rooms], float), xp=np)[0])


def goal_rooms(prep: PreparedHouse, category: int) -> tuple[set[int], int]:
    """(rooms holding an instance of ``category`` that has a success region,
    the number of such instances)."""
    regions = [g for g in prep.fields.instances if g.category == category and len(g.cells)]
    return {g.boxes[0].room for g in regions}, len(regions)


def _first_holding(groups: list[tuple[int, int]]) -> float:
    """Expected rooms without the goal searched before the first that holds it,
    rooms taken group by group (ties within a group in random order); groups
    are (rooms, of which hold the goal)."""
    before = 0.0
    for size, hold in groups:
        if hold:
            return before + (size - hold) / (hold + 1)
        before += size
    return before


def rooms_saved(episodes: list[Episode], houses: dict[int, PreparedHouse], prior: np.ndarray) -> dict[str, float]:
    """The offline room-level bound: per episode, the rooms (other than the
    start room) searched before one holding the goal, in random order and
    in the order of ``prior`` float[G, T] (the training houses' share of the
    goal in each room type, ties in random order); 0 for both where the
    start room holds the goal. Returns the means and their difference."""
    rand, ordered = [], []
    for e in episodes:
        prep = houses[e.house_seed]
        rooms = prep.house.rooms
        holding, _ = goal_rooms(prep, e.goal_category)
        start = room_of(prep.house, e.start_xy)
        if start in holding:
            rand.append(0.0)
            ordered.append(0.0)
            continue
        others = [r for r in range(len(rooms)) if r != start]
        hold = sum(r in holding for r in others)
        rand.append(_first_holding([(len(others), hold)]))
        share = {r: prior[e.goal_category, ROOM_TYPES.index(rooms[r].room_type)] for r in others}
        groups = []
        for value in sorted(set(share.values()), reverse=True):
            same = [r for r in others if share[r] == value]
            groups.append((len(same), sum(r in holding for r in same)))
        ordered.append(_first_holding(groups))
    r, o = float(np.mean(rand)), float(np.mean(ordered))
    return {"random_order": r, "prior_order": o, "rooms_saved": r - o}


def unfavoured_share(houses) -> tuple[float, float]:
    """Goal instances in a room whose type does not favour their category
    (its mean count in ``data/house_priors.json`` under ``favoured_min_count``):
    (the mean over the categories that occur of each one's share, the share
    of all instances). HM3DSem's own figures, by the same rule over its
    labelled regions, are ``HM3D_UNFAVOURED`` in ``ovgjax.bench.world``."""
    priors = load_table("house_priors.json")
    rooms, favoured = priors["rooms"], priors["favoured_min_count"]
    total, off = np.zeros(len(GOAL_CATEGORIES)), np.zeros(len(GOAL_CATEGORIES))
    for house in houses:
        for b in house.objects():
            if b.class_id < len(GOAL_CATEGORIES):
                name = GOAL_CATEGORIES[b.class_id]
                total[b.class_id] += 1
                off[b.class_id] += rooms[house.rooms[b.room].room_type]["mean_count"].get(name, 0.0) < favoured
    seen = total > 0
    return float(np.mean(off[seen] / total[seen])), float(off.sum() / max(total.sum(), 1))


def world_stats(episodes: list[Episode], houses: dict[int, PreparedHouse]) -> dict:
    """The structure of ``episodes`` in their ``houses``: rooms a house (mean,
    min, max), room and navigable area (m²), the rooms holding an episode's
    goal (count and share of the house's rooms), goal instances an episode,
    the share of episodes with a goal instance in the start room, the goal
    instances in rooms whose type does not favour them (``unfavoured_share``,
    over the houses), and the start-to-goal geodesic (mean, median, quartiles, share in each distance
    bin)."""
    seeds = sorted({e.house_seed for e in episodes})
    n_rooms = np.array([len(houses[s].house.rooms) for s in seeds])
    area = np.array([sum(r.area_m2 for r in houses[s].house.rooms) for s in seeds])
    nav = np.array([houses[s].grids.navigable.sum() * GRID.cell_size_m**2 for s in seeds])
    held, share, instances, in_start = [], [], [], []
    for e in episodes:
        prep = houses[e.house_seed]
        rooms, count = goal_rooms(prep, e.goal_category)
        held.append(len(rooms))
        share.append(len(rooms) / len(prep.house.rooms))
        instances.append(count)
        in_start.append(room_of(prep.house, e.start_xy) in rooms)
    per_category, of_instances = unfavoured_share([houses[s].house for s in seeds])
    d = np.array([e.geodesic_distance_m for e in episodes])
    bins = {label: float(np.mean((d >= lo) & (d < hi))) for lo, hi, label in EPISODE.distance_bins}
    return {
        "houses": len(seeds),
        "episodes": len(episodes),
        "rooms_mean": float(n_rooms.mean()),
        "rooms_min": int(n_rooms.min()),
        "rooms_max": int(n_rooms.max()),
        "room_area_m2": float(area.mean()),
        "navigable_m2": float(nav.mean()),
        "goal_rooms": float(np.mean(held)),
        "goal_room_share": float(np.mean(share)),
        "goal_instances": float(np.mean(instances)),
        "goal_in_start_room": float(np.mean(in_start)),
        "goal_unfavoured": per_category,
        "goal_unfavoured_of_instances": of_instances,
        "geodesic_mean_m": float(d.mean()),
        "geodesic_median_m": float(np.median(d)),
        "geodesic_q25_m": float(np.quantile(d, 0.25)),
        "geodesic_q75_m": float(np.quantile(d, 0.75)),
        "distance_bins": bins,
    }
