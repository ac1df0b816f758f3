"""ObjectNav episodes over procedural houses: presets, houses, sampling.

An episode starts at a random navigable pose and names a goal category that
is in the house, reachable, and whose success region is between
``min_geodesic_m`` and ``max_geodesic_m`` away (geodesic). Training and
validation houses come from disjoint seed ranges. Episode files in Habitat's
layout are read and written by :mod:`ovgjax.scene.habitat`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from ovgjax.config import EPISODE
from ovgjax.scene.arrays import HouseGrids, rasterise
from ovgjax.scene.geodesic import GeodesicFields, geodesic_fields
from ovgjax.scene.house import House, HouseConfig, generate_house
from ovgjax.scene.raster import components, distance_to_mask_m

VAL_SEED_OFFSET = 1_000_000  # validation houses use seeds from here on
FORMAT_VERSION = 2  # 2: Habitat's ObjectNav v1 layout (goals_by_category, view points, ovgjax fields in info)


@dataclass(frozen=True)
class Preset:
    """A named episode-set recipe.

    Attributes:
      name: preset name; train_houses, val_houses: number of houses per split;
      train_episodes, val_episodes: episodes per house; house: generator
      settings; min_geodesic_m, max_geodesic_m: bounds of the start-to-goal
      geodesic distance; max_steps: episode step limit; geodesic_ratio:
      Habitat's filter of near-straight episodes (0: off): an episode whose
      geodesic to Euclidean distance ratio r (to the nearest cell of the
      goal's success region) is below it is kept with probability
      20 (r - 0.98)^2 (habitat-lab's PointNav generator, threshold 1.1).
    """

    name: str
    train_houses: int
    val_houses: int
    train_episodes: int
    val_episodes: int
    house: HouseConfig = field(default_factory=HouseConfig)
    min_geodesic_m: float = 1.0
    max_geodesic_m: float = 30.0
    max_steps: int = EPISODE.max_steps
    geodesic_ratio: float = 0.0


PRESETS: dict[str, Preset] = {
    "tiny": Preset(
        "tiny",
        train_houses=3,
        val_houses=2,
        train_episodes=8,
        val_episodes=8,
        house=HouseConfig(min_rooms=3, max_rooms=5, max_side_m=10.0),
    ),
    # MP3D's ObjectNav split: 56 training and 11 validation houses; 200 validation episodes a
    # house give 2,200, the size of MP3D's validation set (2,195). Calibrated to MP3D's structure
    # (docs/design.md, "The mp3d-like world"): one floor of 8-14 rooms (MP3D: 22.8 rooms a
    # building over its floors; HM3DSem: 13.4 labelled regions a scene), a goal category in at
    # most a quarter of them (its instances do not grow with the rooms; 17% on average, HM3DSem's
    # mean share of regions holding a goal category is 18%), and Habitat's ratio filter.
    "mp3d-like": Preset(
        "mp3d-like",
        train_houses=56,
        val_houses=11,
        train_episodes=200,
        val_episodes=200,
        house=HouseConfig(min_rooms=8, max_rooms=14, room_area_m2=(12.0, 20.0), max_side_m=32.0, goal_room_share=0.25),
        geodesic_ratio=1.1,
    ),
    # The mp3d-like houses before the calibration (3-12 rooms, every goal instance kept): the
    # world of the results in docs/results.md dated before it.
    "mp3d-like-v1": Preset("mp3d-like-v1", train_houses=56, val_houses=11, train_episodes=200, val_episodes=200),
}


def house_seeds(preset: Preset, split: str) -> list[int]:
    """Seeds of a split's houses (train from 0, val from ``VAL_SEED_OFFSET``)."""
    if split == "train":
        return list(range(preset.train_houses))
    if split == "val":
        return [VAL_SEED_OFFSET + i for i in range(preset.val_houses)]
    raise ValueError(f"split must be 'train' or 'val', got {split!r}")


def scene_id(seed: int) -> str:
    return f"ovgjax/house_{seed:07d}"


@dataclass(frozen=True)
class Episode:
    """One ObjectNav episode (ovgjax's frame).

    Attributes:
      episode_id: unique within its set; house_seed: the house.
      start_xy: (x, y) metres; start_heading_rad: radians CCW from +x.
      goal_category: goal category id; geodesic_distance_m: start to success
        region.
      goals: what an episode file said of its goals, for checking against the
        regenerated house: (object id or None, (x, y) position, view point
        (x, y) positions) each; empty for episodes ovgjax sampled itself.
    """

    episode_id: str
    house_seed: int
    start_xy: tuple[float, float]
    start_heading_rad: float
    goal_category: int
    geodesic_distance_m: float
    goals: tuple = field(default=(), compare=False)  # what a file claimed, not part of the episode's identity


@dataclass
class PreparedHouse:
    """A house with its grids and oracle fields (what episodes and metrics need)."""

    house: House
    grids: HouseGrids
    fields: GeodesicFields


def prepare_house(seed: int, config: HouseConfig) -> PreparedHouse:
    """Generate, rasterise and solve the oracle fields of one house."""
    house = generate_house(seed, config)
    grids = rasterise(house)
    return PreparedHouse(house, grids, geodesic_fields(house, grids))


def sample_episodes(
    prep: PreparedHouse, n: int, preset: Preset, rng: np.random.Generator, id_prefix: str
) -> list[Episode]:
    """Up to ``n`` episodes in one house (fewer if the house cannot host them)."""
    nav = prep.grids.navigable
    labels = components(nav)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    main = labels == int(np.argmax(sizes))  # start where most of the house is
    cells = np.argwhere(main)
    fields = prep.fields
    out: list[Episode] = []
    if cells.size == 0 or fields.categories.size == 0:
        return out
    tries = 0
    euclid: dict[int, np.ndarray] = {}  # category slot -> metres to its success region, straight
    while len(out) < n and tries < 50 * n:
        tries += 1
        r, c = cells[int(rng.integers(len(cells)))]
        k = int(rng.integers(fields.categories.size))
        d = float(fields.dist[k, r, c])
        if not (preset.min_geodesic_m <= d <= preset.max_geodesic_m):
            continue
        if preset.geodesic_ratio > 0:
            if k not in euclid:
                euclid[k] = distance_to_mask_m(fields.success[k], prep.grids.transform.cell_size_m)
            ratio = d / max(float(euclid[k][r, c]), 1e-6)
            if ratio < preset.geodesic_ratio and rng.random() > 20.0 * (ratio - 0.98) ** 2:
                continue
        x, y = prep.grids.transform.cell_to_world(np.array([r, c]))
        out.append(
            Episode(
                f"{id_prefix}{len(out)}",
                prep.house.seed,
                (round(float(x), 4), round(float(y), 4)),
                round(float(rng.uniform(-math.pi, math.pi)), 5),
                int(fields.categories[k]),
                round(d, 4),
            )
        )
    return out


def prepare_houses(seeds, config: HouseConfig) -> dict[int, PreparedHouse]:
    """:func:`prepare_house` of each distinct seed."""
    return {s: prepare_house(s, config) for s in dict.fromkeys(seeds)}


def generate_split(
    preset: Preset, split: str, progress=None, workers: int = 1
) -> tuple[list[Episode], dict[int, PreparedHouse], dict[str, float]]:
    """All houses and episodes of one split of ``preset``.

    Args:
      progress: optional callable(done, total, message) for progress display.
      workers: processes that generate houses and solve their fields side by
        side (1: in this process); the result is the same for any number.

    Returns:
      (episodes, prepared houses by seed, timing stats; with several workers
      the generate and field seconds are summed over them).
    """
    seeds = house_seeds(preset, split)
    n_ep = preset.train_episodes if split == "train" else preset.val_episodes
    houses: dict[int, PreparedHouse] = {}
    episodes: list[Episode] = []
    t_house = t_field = 0.0
    for i, (seed, prep, dt_house, dt_field) in enumerate(_prepared(seeds, preset.house, workers)):
        t_house += dt_house
        t_field += dt_field
        houses[seed] = prep
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0xE915]))
        episodes += sample_episodes(prep, n_ep, preset, rng, f"{split}-{seed}-")
        if progress:
            progress(i + 1, len(seeds), f"house {seed}: {len(prep.house.rooms)} rooms, {len(prep.house.boxes)} boxes")
    stats = {
        "houses": len(seeds),
        "generate_s": t_house,
        "fields_s": t_field,
        "houses_per_s": len(seeds) / max(t_house, 1e-9),
        "houses_per_s_with_fields": len(seeds) / max(t_house + t_field, 1e-9),
    }
    return episodes, houses, stats


def _timed_prepare(seed: int, config: HouseConfig) -> tuple[int, PreparedHouse, float, float]:
    t0 = time.perf_counter()
    house = generate_house(seed, config)
    grids = rasterise(house)
    t1 = time.perf_counter()
    fields = geodesic_fields(house, grids)
    return seed, PreparedHouse(house, grids, fields), t1 - t0, time.perf_counter() - t1


def generate_houses(seeds: list[int], config: HouseConfig, workers: int = 1) -> list[House]:
    """:func:`generate_house` of each seed, in order, in ``workers`` processes."""
    return list(_each_house(generate_house, seeds, config, workers))


def _prepared(seeds: list[int], config: HouseConfig, workers: int):
    """(seed, prepared house, generate s, fields s) of each seed, in seed order."""
    return _each_house(_timed_prepare, seeds, config, workers)


def _each_house(fn, seeds: list[int], config: HouseConfig, workers: int):
    """``fn(seed, config)`` of each seed, in seed order: in this process, or in
    a pool of ``workers`` (:func:`_host_pool`)."""
    if workers <= 1 or len(seeds) <= 1:
        yield from (fn(s, config) for s in seeds)
        return
    with _host_pool(min(workers, len(seeds))) as pool:
        yield from pool.map(fn, seeds, [config] * len(seeds))


@contextlib.contextmanager
def _host_pool(workers: int):
    """Worker processes for host work: spawned, not forked (the parent may hold
    JAX's threads), and on the CPU backend, so that they do not each claim an
    accelerator's memory (their fields are small FMM solves)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    before = os.environ.get("JAX_PLATFORMS")
    os.environ["JAX_PLATFORMS"] = "cpu"  # inherited by the processes the pool spawns
    try:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            yield pool
    finally:
        if before is None:
            os.environ.pop("JAX_PLATFORMS", None)
        else:
            os.environ["JAX_PLATFORMS"] = before


def under_success_rule(
    episodes: list[Episode], houses: dict[int, PreparedHouse], rule: str
) -> tuple[list[Episode], dict[int, PreparedHouse]]:
    """The same episodes scored under another success ``rule`` (``SUCCESS_RULES``).

    Each house's fields are solved again for ``rule`` and every episode's
    start-to-goal distance is read from its new field (what SPL divides by),
    so both rules can be reported on one set of episodes.

    Raises:
      ValueError: a goal has no success region under ``rule``.
    """
    if rule == EPISODE.success_rule:
        return episodes, houses
    moved = {s: PreparedHouse(p.house, p.grids, geodesic_fields(p.house, p.grids, rule)) for s, p in houses.items()}
    out = []
    for e in episodes:
        prep = moved[e.house_seed]
        try:
            field = prep.fields.field(e.goal_category)
        except KeyError as err:
            raise ValueError(f"episode {e.episode_id}: under the {rule!r} rule {err.args[0]}") from None
        r, c = prep.grids.transform.world_to_cell(np.array(e.start_xy))
        out.append(dataclasses.replace(e, geodesic_distance_m=round(float(field[r, c]), 4)))
    return out, moved


def distance_bin(distance_m: float) -> str:
    """The label of the start-to-goal distance bin (``EPISODE.distance_bins``) holding ``distance_m``."""
    return next(label for lo, hi, label in EPISODE.distance_bins if lo <= distance_m < hi)


def stratify(episodes: list[Episode], total: int | None = None) -> list[Episode]:
    """An equal number of episodes from each distance bin: ``total // bins``
    each (all bins as full as the smallest where ``total`` is None), spread
    over the houses within each bin, the bins taken in turn so that any
    prefix stays balanced.

    Raises:
      ValueError: a bin holds fewer episodes than its share (naming the bin,
        its count and the largest total the set can stratify).
    """
    by_bin = {label: [] for _, _, label in EPISODE.distance_bins}
    for e in episodes:
        by_bin[distance_bin(e.geodesic_distance_m)].append(e)
    smallest = min(len(v) for v in by_bin.values())
    per = smallest if total is None else total // len(by_bin)
    if per == 0 or per > smallest:
        counts = ", ".join(f"{label}: {len(v)}" for label, v in by_bin.items())
        raise ValueError(
            f"cannot stratify {total if total is not None else len(episodes)} episodes over the distance bins "
            f"({counts}); at most {len(by_bin) * smallest} can be drawn equally (at least {len(by_bin)})"
        )
    queues = [interleave(v)[:per] for v in by_bin.values()]
    return [q[k] for k in range(per) for q in queues]


def interleave(episodes: list[Episode]) -> list[Episode]:
    """``episodes`` reordered round-robin over their houses (each house's own
    order kept), so that any prefix of the list spreads over every house."""
    by_house: dict[int, list[Episode]] = {}
    for e in episodes:
        by_house.setdefault(e.house_seed, []).append(e)
    queues = list(by_house.values())
    out: list[Episode] = []
    for k in range(max((len(q) for q in queues), default=0)):
        out += [q[k] for q in queues if k < len(q)]
    return out
