"""Episode sets as files in Habitat's ObjectNav layout: writing, reading, checking.

Saved as JSON shaped like Habitat's ObjectNav datasets: ``episodes`` with
``episode_id``, ``scene_id``, ``start_position`` [x, y, z] and
``start_rotation`` [qx, qy, qz, qw] in Habitat's frame (y up; ovgjax's ground
point (x, y) is Habitat (x, 0, -y), heading theta is a rotation of
theta - pi/2 about +y), ``object_category``, ``info.geodesic_distance``,
``goals`` (the category's instances), plus ovgjax's own ``house_seed`` and
``start_xy_heading`` (x m, y m, heading rad, ovgjax's frame). A file is
checked against the houses it names before any episode of it runs.
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import math
import re
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ovgjax.config import EPISODE, GOAL_CATEGORIES
from ovgjax.files import write_atomic
from ovgjax.scene.episodes import FORMAT_VERSION, Episode, PreparedHouse, Preset, scene_id
from ovgjax.scene.geodesic import InstanceRegion
from ovgjax.scene.house import HouseConfig
from ovgjax.scene.raster import distance_to_mask_m


def _habitat_rotation(heading_rad: float) -> list[float]:
    phi = heading_rad - math.pi / 2
    return [0.0, math.sin(phi / 2), 0.0, math.cos(phi / 2)]


# Written view points lie on every VIEW_POINT_STRIDE-th cell (0.1 m), plus any
# region cell farther than Habitat's success distance from all of those, so
# every cell of ovgjax's success region is within that distance of one.
VIEW_POINT_STRIDE = 2


def _habitat_xyz(x: float, y: float, z: float = 0.0) -> list[float]:
    """Habitat's frame (y up, -z forward) of ovgjax's world point (x, y, height z)."""
    return [round(float(x), 4), round(float(z), 4), round(float(-y), 4)]


def _view_points(prep: PreparedHouse, region: InstanceRegion) -> list[dict[str, Any]]:
    """The ObjectViewLocation rows of one instance: agent states facing the object."""
    cells = region.mask(prep.grids.navigable.shape)
    rows, cols = np.indices(cells.shape)
    chosen = cells & (rows % VIEW_POINT_STRIDE == 0) & (cols % VIEW_POINT_STRIDE == 0)
    far = distance_to_mask_m(chosen, prep.grids.transform.cell_size_m) > EPISODE.habitat_view_point_distance_m
    chosen |= cells & far
    centre = np.mean([b.centre[:2] for b in region.boxes], axis=0)
    out = []
    for x, y in prep.grids.transform.cell_to_world(np.argwhere(chosen)):
        heading = math.atan2(centre[1] - y, centre[0] - x)
        out.append(
            {
                "agent_state": {"position": _habitat_xyz(x, y), "rotation": _habitat_rotation(heading)},
                "iou": None,  # Habitat's view-quality score; ovgjax does not render it
            }
        )
    return out


def _goals(prep: PreparedHouse, category: int) -> list[dict[str, Any]]:
    """Habitat ObjectGoal rows of every instance of ``category`` in the house,
    with the view points of its success region (the house's fields')."""
    out = []
    for region in prep.fields.instances:
        if region.category != category or len(region.cells) == 0:
            continue  # seen from nowhere near it: no success there (Habitat's files leave such goals out)
        c = np.mean([b.centre for b in region.boxes], axis=0)
        room = region.boxes[0].room
        out.append(
            {
                "position": _habitat_xyz(c[0], c[1], c[2]),
                "radius": None,
                "object_id": str(region.instance_id),
                "object_name": f"{GOAL_CATEGORIES[category]}_{region.instance_id}",
                "object_name_id": region.instance_id,
                "object_category": GOAL_CATEGORIES[category],
                "room_id": str(room),
                "room_name": prep.house.rooms[room].room_type if 0 <= room < len(prep.house.rooms) else None,
                "view_points": _view_points(prep, region),
            }
        )
    return out


def goals_key(scene: str, category: str) -> str:
    """Habitat's key of an episode's goals in ``goals_by_category``: the scene file's name and the category."""
    return f"{Path(scene).name}_{category}"


def episodes_to_json(
    episodes: list[Episode], houses: dict[int, PreparedHouse], preset: Preset, split: str
) -> dict[str, Any]:
    """The episode set in Habitat's ObjectNav v1 layout (as ``ObjectNavDatasetV1.from_json`` reads it).

    Goals sit once per (scene, category) in ``goals_by_category``, each with
    its view points (:data:`VIEW_POINT_STRIDE`); ovgjax's own episode fields
    (house seed, exact start pose) are under each episode's ``info``, and the
    house recipe, preset and success rule at the top level.
    """
    rules = {houses[e.house_seed].fields.rule for e in episodes}
    if len(rules) > 1:
        raise ValueError(f"the houses' fields were built under different success rules: {sorted(rules)}")
    rows, goals = [], {}
    for e in episodes:
        x, y = e.start_xy
        scene, category = scene_id(e.house_seed), GOAL_CATEGORIES[e.goal_category]
        key = goals_key(scene, category)
        if key not in goals:
            goals[key] = _goals(houses[e.house_seed], e.goal_category)
        rows.append(
            {
                "episode_id": e.episode_id,
                "scene_id": scene,
                "start_position": _habitat_xyz(x, y),
                "start_rotation": _habitat_rotation(e.start_heading_rad),
                "object_category": category,
                "info": {
                    "geodesic_distance": e.geodesic_distance_m,
                    "house_seed": e.house_seed,
                    "start_xy_heading": [x, y, e.start_heading_rad],
                },
                "goals": [],
            }
        )
    ids = {c: i for i, c in enumerate(GOAL_CATEGORIES)}
    return {
        "format": "ovgjax-objectnav",
        "version": FORMAT_VERSION,
        "preset": preset.name,
        "split": split,
        "house_config": dataclasses.asdict(preset.house),
        "max_steps": preset.max_steps,
        "success_rule": rules.pop() if rules else EPISODE.success_rule,
        "category_to_task_category_id": ids,
        # ovgjax's house annotation uses the goal ids themselves.
        "category_to_scene_annotation_category_id": dict(ids),
        "goals_by_category": goals,
        "episodes": rows,
    }


def save_episodes(path: str | Path, doc: dict[str, Any]) -> Path:
    """Write an episode-set document atomically (gzip-compressed when ``path`` ends in ``.gz``)."""
    text = json.dumps(doc, indent=1)
    return write_atomic(path, gzip.compress(text.encode(), mtime=0) if str(path).endswith(".gz") else text)


_SEED_OF_SCENE = re.compile(r"house_(\d+)(?:\.\w+)*$")


def _finite(values, n: int, what: str) -> list[float]:
    """``values`` as ``n`` finite floats, or a ValueError saying what is wrong with ``what``."""
    if not isinstance(values, (list, tuple)) or len(values) != n:
        raise ValueError(f"{what} must be a list of {n} numbers, got {values!r}")
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a list of {n} numbers, got {values!r}") from None
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{what} holds a non-finite number: {values!r}")
    return out


def _episode(row: dict[str, Any], goals_by_category: dict[str, Any]) -> Episode:
    """One episode row (ovgjax's fields where present, under ``info`` or, in
    version-1 files, beside it; else Habitat's), checked."""
    cat = row["object_category"]
    if cat not in GOAL_CATEGORIES:
        raise ValueError(f"unknown object_category {cat!r} (known: {', '.join(GOAL_CATEGORIES)})")
    info = row["info"]
    if not isinstance(info, dict):
        raise ValueError(f"info must be an object, got {info!r}"[:200])
    ours = {k: info.get(k, row.get(k)) for k in ("house_seed", "start_xy_heading")}
    if ours["house_seed"] is not None:
        seed = ours["house_seed"]
    else:
        found = _SEED_OF_SCENE.search(str(row["scene_id"]))
        if not found:
            raise ValueError(f"scene_id {row['scene_id']!r} names no ovgjax house (expected .../house_NNNNNNN)")
        seed = int(found.group(1))
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"house_seed must be an integer >= 0, got {seed!r}")
    if ours["start_xy_heading"] is not None:
        x, y, h = _finite(ours["start_xy_heading"], 3, "start_xy_heading")
    else:  # Habitat: (x, 0, -y) and a rotation of heading - pi/2 about +y
        hx, _, hz = _finite(row["start_position"], 3, "start_position")
        qx, qy, qz, qw = _finite(row["start_rotation"], 4, "start_rotation")
        x, y, h = hx, -hz, 2.0 * math.atan2(qy, qw) + math.pi / 2
    distance = row["info"]["geodesic_distance"]
    if not isinstance(distance, (int, float)) or not math.isfinite(distance) or distance < 0:
        raise ValueError(f"info.geodesic_distance must be a finite number >= 0, got {distance!r}")
    goals = row.get("goals") or goals_by_category.get(goals_key(str(row["scene_id"]), cat))
    if not isinstance(goals, list) or not goals:
        raise ValueError(
            f"no goals: neither the episode's goals nor goals_by_category[{goals_key(str(row['scene_id']), cat)!r}] "
            "is a non-empty list of the category's objects"
        )
    said = []
    for k, goal in enumerate(goals):
        if not isinstance(goal, dict) or goal.get("object_category", cat) != cat:
            raise ValueError(f"goal {k} is not an object of category {cat!r}: {goal!r}"[:200])
        gx, _, gz = _finite(goal.get("position"), 3, f"goal {k} position")
        views = goal.get("view_points") or []
        if not isinstance(views, list):
            raise ValueError(f"goal {k} view_points must be a list, got {views!r}"[:200])
        points = []
        for j, view in enumerate(views):
            state = view.get("agent_state") if isinstance(view, dict) else None
            if not isinstance(state, dict):
                raise ValueError(f"goal {k} view point {j} has no agent_state: {view!r}"[:200])
            vx, _, vz = _finite(state.get("position"), 3, f"goal {k} view point {j} position")
            points.append((vx, -vz))
        object_id = goal.get("object_id")
        said.append((None if object_id is None else str(object_id), (gx, -gz), tuple(points)))
    return Episode(str(row["episode_id"]), seed, (x, y), h, GOAL_CATEGORIES.index(cat), float(distance), tuple(said))


def load_episodes(
    path: str | Path, house_config: HouseConfig | None = None
) -> tuple[list[Episode], HouseConfig, dict[str, Any]]:
    """Read and check an episode set (``.json`` or ``.json.gz``); returns
    (episodes, the house config, the document).

    ovgjax writes Habitat's ObjectNav v1 layout with its own fields under each
    episode's ``info``; files without them are read as Habitat's: the house
    comes from ``scene_id`` (``.../house_NNNNNNN``), the start pose from
    ``start_position`` / ``start_rotation``, the goals from the episode or
    ``goals_by_category``, and a document without ``house_config`` takes
    ``house_config``. Version-1 files (ovgjax's fields beside ``info``, goals
    in each episode) still load. Whether each start lies in its
    house is :func:`check_in_houses`'s part (it needs the houses).

    Raises:
      ValueError: naming the file, the episode and the problem: not JSON, a
        missing field, a non-finite pose, an unknown category, a negative
        distance, goals that are not the category's objects, repeated ids.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
        doc = json.loads(gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw)
    except (OSError, EOFError, zlib.error, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: cannot read the episode set ({type(err).__name__}: {err})") from err
    if not isinstance(doc, dict) or not isinstance(doc.get("episodes"), list):
        raise ValueError(f"{path}: not an ObjectNav episode set (no 'episodes' list)")
    if doc.get("format", "ovgjax-objectnav") != "ovgjax-objectnav":
        raise ValueError(f"{path}: not an ovgjax episode set (format={doc.get('format')!r})")
    try:
        if "house_config" in doc:
            cfg = HouseConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in doc["house_config"].items()})
        elif house_config is not None:
            cfg = house_config
        else:
            raise ValueError("no house_config, and none was given")
    except TypeError as err:
        raise ValueError(f"{path}: bad house_config ({err})") from err
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from err
    goals_by_category = doc.get("goals_by_category", {})
    if not isinstance(goals_by_category, dict):
        raise ValueError(f"{path}: goals_by_category must be an object keyed by scene and category")
    out, seen = [], set()
    for i, row in enumerate(doc["episodes"]):
        name = row.get("episode_id", i) if isinstance(row, dict) else i
        try:
            episode = _episode(row, goals_by_category)
        except (KeyError, TypeError) as err:
            raise ValueError(f"{path}: episode {name!r}: missing or malformed field {err}") from err
        except ValueError as err:
            raise ValueError(f"{path}: episode {name!r}: {err}") from err
        if episode.episode_id in seen:
            raise ValueError(f"{path}: episode id {episode.episode_id!r} appears twice")
        seen.add(episode.episode_id)
        out.append(episode)
    if not out:
        raise ValueError(f"{path}: the episode set holds no episode")
    return out, cfg, doc


# How far a file's goal may lie from the instance the house has (m): its
# footprint's centre, which ovgjax writes, rounded; a foreign file's centre
# of the object's mesh.
GOAL_POSITION_TOLERANCE_M = 0.5


def check_in_houses(
    episodes: list[Episode], houses: dict[int, PreparedHouse], path: str | Path, trust_file: bool = False
) -> None:
    """Every episode starts on a navigable cell of its house, whose goal
    category the house holds; unless ``trust_file``, also what the file says
    beyond that agrees with the regenerated house: the start-to-goal
    geodesic distance within a cell of the house's field, each goal an
    instance of the category (by object id where given, else by position,
    within ``GOAL_POSITION_TOLERANCE_M``), each view point in that
    instance's success region (within a cell).

    Raises:
      ValueError: naming ``path`` (the episodes' file), the episode and the
        problem, with ``--trust-file`` as the way to keep the file's values.
    """
    for e in episodes:
        prep = houses[e.house_seed]
        grids = prep.grids
        r, c = grids.transform.world_to_cell(np.array(e.start_xy))
        h, w = grids.navigable.shape
        where = f"{path}: episode {e.episode_id!r} (house {e.house_seed})"
        if not (0 <= r < h and 0 <= c < w):
            size = prep.house.size_m
            raise ValueError(f"{where}: start {e.start_xy} lies outside the house ({size[0]:.1f} x {size[1]:.1f} m)")
        if not grids.navigable[r, c]:
            raise ValueError(f"{where}: start {e.start_xy} is not a navigable cell (inside a wall or object)")
        if e.goal_category not in set(int(k) for k in prep.fields.categories):
            raise ValueError(f"{where}: the house holds no {GOAL_CATEGORIES[e.goal_category]!r}")
        if not trust_file:
            _check_said(e, prep, where)


def _check_said(e: Episode, prep: PreparedHouse, where: str) -> None:
    """The file's distance, goals and view points of ``e`` against its house (:func:`check_in_houses`)."""
    t = prep.grids.transform
    hint = "(pass --trust-file to evaluate with the file's values as they are)"
    r, c = t.world_to_cell(np.array(e.start_xy))
    true = float(prep.fields.field(e.goal_category)[r, c])
    if not abs(true - e.geodesic_distance_m) <= t.cell_size_m + 1e-3:
        raise ValueError(
            f"{where}: the file's geodesic_distance {e.geodesic_distance_m:g} m differs from the house's "
            f"{true:.3f} m by more than a cell ({t.cell_size_m} m) {hint}"
        )
    regions = [g for g in prep.fields.instances if g.category == e.goal_category]
    for k, (object_id, xy, views) in enumerate(e.goals):
        centres = [np.mean([b.centre[:2] for b in g.boxes], axis=0) for g in regions]
        if object_id is not None and object_id.lstrip("-").isdigit():
            match = [i for i, g in enumerate(regions) if g.instance_id == int(object_id)]
            if not match:
                raise ValueError(
                    f"{where}: goal {k} names object {object_id}, which is no "
                    f"{GOAL_CATEGORIES[e.goal_category]} of the house {hint}"
                )
        else:
            match = list(range(len(regions)))
        near = [i for i in match if np.linalg.norm(centres[i] - np.asarray(xy)) <= GOAL_POSITION_TOLERANCE_M]
        if not near:
            raise ValueError(
                f"{where}: goal {k} at {tuple(round(v, 2) for v in xy)} is farther than "
                f"{GOAL_POSITION_TOLERANCE_M} m from every {GOAL_CATEGORIES[e.goal_category]} of the house "
                f"{'it names ' if object_id is not None else ''}{hint}"
            )
        region = np.zeros(prep.grids.navigable.shape, bool)
        for i in near:
            region |= regions[i].mask(region.shape)
        grown = region.copy()  # within a cell of the region
        grown[1:] |= region[:-1]
        grown[:-1] |= region[1:]
        grown[:, 1:] |= region[:, :-1]
        grown[:, :-1] |= region[:, 1:]
        for j, v in enumerate(views):
            vr, vc = t.world_to_cell(np.asarray(v))
            inside = 0 <= vr < region.shape[0] and 0 <= vc < region.shape[1] and grown[vr, vc]
            if not inside:
                raise ValueError(
                    f"{where}: goal {k} view point {j} at {tuple(round(q, 2) for q in v)} is not in the "
                    f"object's success region (where it is seen from within 1 m) {hint}"
                )
