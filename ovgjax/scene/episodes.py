"""ObjectNav episodes over procedural houses, in Habitat's episode layout.

An episode starts at a random navigable pose and names a goal category that
is in the house, reachable, and whose success region is between
``min_geodesic_m`` and ``max_geodesic_m`` away (geodesic). Training and
validation houses come from disjoint seed ranges.

Saved as JSON shaped like Habitat's ObjectNav datasets: ``episodes`` with
``episode_id``, ``scene_id``, ``start_position`` [x, y, z] and
``start_rotation`` [qx, qy, qz, qw] in Habitat's frame (y up; ovgjax's ground
point (x, y) is Habitat (x, 0, -y), heading theta is a rotation of
theta - pi/2 about +y), ``object_category``, ``info.geodesic_distance``,
``goals`` (the category's instances), plus ovgjax's own ``house_seed`` and
``start_xy_heading`` (x m, y m, heading rad, ovgjax's frame).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ovgjax.config import EPISODE, GOAL_CATEGORIES
from ovgjax.scene.arrays import HouseGrids, rasterise
from ovgjax.scene.geodesic import GeodesicFields, geodesic_fields
from ovgjax.scene.house import House, HouseConfig, generate_house
from ovgjax.scene.raster import components

VAL_SEED_OFFSET = 1_000_000  # validation houses use seeds from here on
FORMAT_VERSION = 1


@dataclass(frozen=True)
class Preset:
    """A named episode-set recipe.

    Attributes:
      name: preset name; train_houses, val_houses: number of houses per split;
      train_episodes, val_episodes: episodes per house; house: generator
      settings; min_geodesic_m, max_geodesic_m: bounds of the start-to-goal
      geodesic distance; max_steps: episode step limit.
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


PRESETS: dict[str, Preset] = {
    "tiny": Preset(
        "tiny",
        train_houses=3,
        val_houses=2,
        train_episodes=8,
        val_episodes=8,
        house=HouseConfig(min_rooms=3, max_rooms=5, max_side_m=10.0),
    ),
    "mp3d-like": Preset("mp3d-like", train_houses=56, val_houses=11, train_episodes=200, val_episodes=100),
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
    """

    episode_id: str
    house_seed: int
    start_xy: tuple[float, float]
    start_heading_rad: float
    goal_category: int
    geodesic_distance_m: float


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
    while len(out) < n and tries < 50 * n:
        tries += 1
        r, c = cells[int(rng.integers(len(cells)))]
        k = int(rng.integers(fields.categories.size))
        d = float(fields.dist[k, r, c])
        if not (preset.min_geodesic_m <= d <= preset.max_geodesic_m):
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


def _habitat_rotation(heading_rad: float) -> list[float]:
    phi = heading_rad - math.pi / 2
    return [0.0, math.sin(phi / 2), 0.0, math.cos(phi / 2)]


def _goals(house: House, category: int) -> list[dict[str, Any]]:
    return [
        {
            "object_id": b.instance_id,
            "object_category": GOAL_CATEGORIES[category],
            "position": [b.centre[0], b.centre[2], -b.centre[1]],
            "half_extents": list(b.half),
            "yaw_rad": b.yaw,
            "room": b.room,
        }
        for b in house.objects()
        if b.class_id == category
    ]


def episodes_to_json(episodes: list[Episode], houses: dict[int, House], preset: Preset, split: str) -> dict[str, Any]:
    """The Habitat-layout JSON document of an episode set."""
    rows = []
    for e in episodes:
        x, y = e.start_xy
        rows.append(
            {
                "episode_id": e.episode_id,
                "scene_id": scene_id(e.house_seed),
                "house_seed": e.house_seed,
                "start_position": [x, 0.0, -y],
                "start_rotation": _habitat_rotation(e.start_heading_rad),
                "start_xy_heading": [x, y, e.start_heading_rad],
                "object_category": GOAL_CATEGORIES[e.goal_category],
                "info": {"geodesic_distance": e.geodesic_distance_m},
                "goals": _goals(houses[e.house_seed], e.goal_category),
            }
        )
    return {
        "format": "ovgjax-objectnav",
        "version": FORMAT_VERSION,
        "preset": preset.name,
        "split": split,
        "house_config": dataclasses.asdict(preset.house),
        "max_steps": preset.max_steps,
        "category_to_task_category_id": {c: i for i, c in enumerate(GOAL_CATEGORIES)},
        "episodes": rows,
    }


def save_episodes(path: str | Path, doc: dict[str, Any]) -> Path:
    """Write an episode-set document atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(path)
    return path


def load_episodes(path: str | Path) -> tuple[list[Episode], HouseConfig, dict[str, Any]]:
    """Read an episode set; returns (episodes, the house config, the document).

    Raises:
      ValueError: naming the file and the problem when it is not an ovgjax
        episode set or a field is missing or out of range.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: cannot read episode set ({err})") from err
    if doc.get("format") != "ovgjax-objectnav":
        raise ValueError(f"{path}: not an ovgjax episode set (format={doc.get('format')!r})")
    try:
        cfg = HouseConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in doc["house_config"].items()})
        out = []
        for i, row in enumerate(doc["episodes"]):
            cat = row["object_category"]
            if cat not in GOAL_CATEGORIES:
                raise ValueError(f"episode {i}: unknown object_category {cat!r}")
            x, y, h = row["start_xy_heading"]
            out.append(
                Episode(
                    str(row["episode_id"]),
                    int(row["house_seed"]),
                    (float(x), float(y)),
                    float(h),
                    GOAL_CATEGORIES.index(cat),
                    float(row["info"]["geodesic_distance"]),
                )
            )
    except (KeyError, TypeError) as err:
        raise ValueError(f"{path}: malformed episode set (missing or bad field {err})") from err
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from err
    return out, cfg, doc


def generate_split(
    preset: Preset, split: str, progress=None
) -> tuple[list[Episode], dict[int, PreparedHouse], dict[str, float]]:
    """All houses and episodes of one split of ``preset``.

    Args:
      progress: optional callable(done, total, message) for progress display.

    Returns:
      (episodes, prepared houses by seed, timing stats).
    """
    seeds = house_seeds(preset, split)
    n_ep = preset.train_episodes if split == "train" else preset.val_episodes
    houses: dict[int, PreparedHouse] = {}
    episodes: list[Episode] = []
    t_house = t_field = 0.0
    for i, seed in enumerate(seeds):
        t0 = time.perf_counter()
        house = generate_house(seed, preset.house)
        grids = rasterise(house)
        t1 = time.perf_counter()
        fields = geodesic_fields(house, grids)
        t2 = time.perf_counter()
        t_house += t1 - t0
        t_field += t2 - t1
        prep = PreparedHouse(house, grids, fields)
        houses[seed] = prep
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0xE915]))
        episodes += sample_episodes(prep, n_ep, preset, rng, f"{split}-{seed}-")
        if progress:
            progress(i + 1, len(seeds), f"house {seed}: {len(house.rooms)} rooms, {len(house.boxes)} boxes")
    stats = {
        "houses": len(seeds),
        "generate_s": t_house,
        "fields_s": t_field,
        "houses_per_s": len(seeds) / max(t_house, 1e-9),
        "houses_per_s_with_fields": len(seeds) / max(t_house + t_field, 1e-9),
    }
    return episodes, houses, stats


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
