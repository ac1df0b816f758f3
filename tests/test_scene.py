"""Procedural houses: reachability, determinism, priors, packing, episodes."""

import collections
import gzip
import json

import numpy as np
import pytest

from ovgjax.config import EPISODE, GOAL_CATEGORIES
from ovgjax.scene import (
    PRESETS,
    Episode,
    HouseConfig,
    distance_bin,
    episodes_to_json,
    generate_house,
    generate_split,
    load_episodes,
    rasterise,
    save_episodes,
    scene_arrays,
    stratify,
    success_regions,
    vocab,
)
from ovgjax.scene.episodes import scene_id
from ovgjax.scene.habitat import goals_key
from ovgjax.scene.raster import components
from ovgjax.testing import skfmm_distance

TINY = PRESETS["tiny"]


@pytest.fixture(scope="module")
def tiny_split():
    return generate_split(TINY, "train")


def _room_cells(grids, room):
    return (grids.room == room) & grids.navigable


@pytest.mark.parametrize("seed", [0, 1, 7, 42])
def test_every_room_reachable_from_every_other(seed):
    house = generate_house(seed)
    grids = rasterise(house)
    labels = components(grids.navigable)
    seen = set()
    for r in range(len(house.rooms)):
        cells = _room_cells(grids, r)
        assert cells.any(), f"room {r} ({house.rooms[r].room_type}) has no navigable cell"
        # The room's largest navigable part belongs to the house's one component.
        counts = np.bincount(labels[cells])
        seen.add(int(np.argmax(counts)))
    assert len(seen) == 1, f"rooms fall into {len(seen)} separate components"
    assert 3 <= len(house.rooms) <= 12
    w, d = house.size_m
    assert 6.0 <= w <= 20.0 and 6.0 <= d <= 20.0


def test_same_seed_same_house_byte_for_byte():
    a, b = scene_arrays(generate_house(11)), scene_arrays(generate_house(11))
    for x, y in zip(a, b):
        assert x.tobytes() == y.tobytes()
    c = scene_arrays(generate_house(12))
    assert a.centre.tobytes() != c.centre.tobytes()


def test_max_boxes_overflow_raises():
    house = generate_house(3)
    with pytest.raises(ValueError, match="max_boxes"):
        scene_arrays(house, max_boxes=len(house.boxes) - 1)
    arr = scene_arrays(house, max_boxes=len(house.boxes))
    assert arr.valid.all()


def test_padding_boxes_are_parked():
    arr = scene_arrays(generate_house(3), max_boxes=600)
    pad = ~arr.valid
    assert pad.any()
    assert np.all(arr.centre[pad, 2] < -100) and np.all(arr.half[pad] == 0)
    assert np.all(arr.class_id[pad] == -1)
    assert len(set(arr.instance_id[arr.valid].tolist())) == arr.valid.sum()


def test_objects_inside_their_room_and_off_the_agent_path_at_doors():
    v = vocab()
    for seed in range(5):
        house = generate_house(seed)
        for b in house.objects():
            x0, y0, x1, y1 = house.rooms[b.room].rect
            assert x0 - 1e-6 <= b.centre[0] <= x1 + 1e-6 and y0 - 1e-6 <= b.centre[1] <= y1 + 1e-6
        grids = rasterise(house)
        for d in house.doors:
            cell = grids.transform.world_to_cell(np.array(d.centre))
            assert grids.navigable[tuple(cell)], f"door {d} of house {seed} is blocked"
        assert any(b.class_id == v.wall_id for b in house.boxes)


def test_priors_respected_over_200_houses_with_atypical_share():
    v = vocab()
    cfg = HouseConfig(max_rooms=8)
    where = collections.defaultdict(collections.Counter)
    atypical = total = 0
    for seed in range(200):
        house = generate_house(seed, cfg)
        for b in house.objects():
            where[v.classes[b.class_id]][house.rooms[b.room].room_type] += 1
            atypical += b.atypical
            total += 1
    share = lambda cat, room: where[cat][room] / max(sum(where[cat].values()), 1)
    assert share("toilet", "bathroom") > 0.7
    assert share("bed", "bedroom") > 0.7
    assert share("shower", "bathroom") > 0.7
    assert share("sofa", "living_room") + share("sofa", "office") > 0.6
    assert share("counter", "kitchen") > 0.5
    # ... yet toilets and beds also turn up elsewhere, at about the configured share.
    assert share("toilet", "bathroom") < 0.97 and share("bed", "bedroom") < 0.97
    assert 0.08 < atypical / total < 0.2
    # All 21 goal categories occur across the houses.
    assert set(GOAL_CATEGORIES) <= set(where)


def test_rasterised_navigable_excludes_obstacles_with_agent_radius():
    house = generate_house(5)
    grids = rasterise(house)
    from ovgjax.scene.raster import distance_to_mask_m

    d = distance_to_mask_m(grids.obstacle, grids.transform.cell_size_m)
    assert np.all(d[grids.navigable] > 0.18)
    assert not (grids.navigable & grids.obstacle).any()
    # Round trip of the transform at cell centres.
    t = grids.transform
    cells = np.array([[3, 4], [10, 20], [t.shape[0] - 1, t.shape[1] - 1]])
    np.testing.assert_array_equal(t.world_to_cell(t.cell_to_world(cells)), cells)


def test_geodesic_fields_match_reference_and_episodes_in_bounds(tiny_split):
    episodes, houses, _ = tiny_split
    assert len(episodes) >= TINY.train_episodes * TINY.train_houses // 2
    for prep in houses.values():
        f = prep.fields
        assert f.categories.size > 0
        k = 0
        ref = skfmm_distance(prep.grids.navigable, f.success[k], prep.grids.transform.cell_size_m)
        fin = np.isfinite(ref)
        np.testing.assert_array_equal(np.isfinite(f.dist[k]), fin)
        np.testing.assert_allclose(f.dist[k][fin], ref[fin], rtol=1e-4, atol=1e-4)
        # Success regions: navigable and within 1 m of an instance.
        assert not (f.success & ~prep.grids.navigable).any()
    for e in episodes:
        prep = houses[e.house_seed]
        field = prep.fields.field(e.goal_category)
        cell = prep.grids.transform.world_to_cell(np.array(e.start_xy))
        assert prep.grids.navigable[tuple(cell)]
        assert np.isfinite(field[tuple(cell)])
        assert 1.0 <= e.geodesic_distance_m <= 30.0
        assert abs(field[tuple(cell)] - e.geodesic_distance_m) < 1e-3


def test_success_region_within_success_distance(tiny_split):
    """View-point regions (the default) lie inside the 1 m regions of the
    ``distance`` rule, which hold every navigable cell near an instance."""
    _, houses, _ = tiny_split
    prep = next(iter(houses.values()))
    cat = int(prep.fields.categories[0])
    from ovgjax.scene.raster import distance_to_mask_m, fill_box

    fp = np.zeros(prep.grids.navigable.shape, np.uint8)
    for b in prep.house.objects():
        if b.class_id == cat:
            fill_box(fp, prep.grids.transform, b.centre[:2], b.half[:2], b.yaw)
    d = distance_to_mask_m(fp.astype(bool), prep.grids.transform.cell_size_m)
    cats, near = success_regions(prep.house, prep.grids, "distance")
    near = near[list(cats).index(cat)]
    assert np.array_equal(near, (d <= EPISODE.success_distance_m) & prep.grids.navigable)
    succ = prep.fields.success[0]
    assert succ.any() and np.all(near[succ])


def _room_with(*objects):
    """A 4 m x 2 m room (walls 2.5 m high) holding ``objects``: Box tuples
    (centre, half, class name, instance id)."""
    from ovgjax.scene.house import Box, House, Room
    from ovgjax.testing import walled_room

    v = vocab()
    m = v.material_id("cream paint")
    boxes = walled_room(0.0, 0.0, 4.0, 2.0, m, m)
    for centre, half, name, inst in objects:
        cls = v.class_id(name)
        boxes.append(Box(centre, half, 0.0, cls, m, inst, 0))
    house = House(0, (4.0, 2.0), [Room("living room", (0.0, 0.0, 4.0, 2.0), "oak", "cream paint")], [], boxes)
    return house, rasterise(house)


def test_view_points_leave_out_cells_behind_a_wall():
    """A chair against the far side of a full-height wall: the cells on the
    near side lie within 1 m of it but cannot see it, so standing there is not
    a success; the cells on its own side all see it."""
    chair = GOAL_CATEGORIES.index("chair")
    house, grids = _room_with(
        ((2.0, 1.0, 1.25), (0.05, 1.0, 1.25), "wall", 20),  # splits the room at x = 2
        ((2.3, 1.0, 0.45), (0.2, 0.2, 0.45), "chair", 21),
    )
    x = grids.transform.cell_to_world(np.argwhere(np.ones(grids.navigable.shape, bool)))[:, 0].reshape(
        grids.navigable.shape
    )
    (cat,), (near,) = success_regions(house, grids, "distance")
    (cat_v,), (seen,) = success_regions(house, grids, "view-points")
    assert cat == cat_v == chair
    behind, front = near & (x < 2.0), near & (x > 2.0)
    assert behind.sum() > 50 and front.sum() > 200
    assert not seen[behind].any()
    assert seen[front].all()


def test_view_points_need_the_object_inside_the_vertical_field_of_view():
    """A cushion on the floor is below the camera's view from the cells right
    beside it (the camera does not tilt) and in view from farther away."""
    house, grids = _room_with(((2.0, 1.0, 0.075), (0.2, 0.2, 0.075), "cushion", 21))
    (_,), (near,) = success_regions(house, grids, "distance")
    (_,), (seen,) = success_regions(house, grids, "view-points")
    from ovgjax.scene.raster import distance_to_mask_m, fill_box

    fp = fill_box(np.zeros(grids.navigable.shape, np.uint8), grids.transform, (2.0, 1.0), (0.2, 0.2), 0.0)
    d = distance_to_mask_m(fp.astype(bool), grids.transform.cell_size_m)
    assert not seen[near & (d < 0.6)].any()
    assert seen[near & (d > 0.95)].all()


def test_segments_blocked_by_a_turned_box_and_not_beside_or_touching_it():
    from ovgjax.scene.house import Box
    from ovgjax.scene.viewpoints import segments_blocked

    box = Box((0.0, 0.0, 0.5), (1.0, 0.1, 0.5), np.pi / 2, 0, 0, 1, 0)  # turned: spans y in [-1, 1], x in [-0.1, 0.1]
    eyes = np.array([[-1.0, 0.0, 0.5], [-1.0, 1.5, 0.5], [-1.0, 0.0, 1.0], [-1.0, 0.5, 0.5], [-1.0, 0.0, 0.5]])
    targets = np.array([[1.0, 0.0, 0.5], [1.0, 1.5, 0.5], [1.0, 0.0, 1.0], [1.0, 0.5, 1.2], [-0.1, 0.0, 0.5]])
    assert segments_blocked(eyes, targets, [box]).tolist() == [True, False, False, True, False]


def test_train_and_val_houses_disjoint():
    from ovgjax.scene import house_seeds

    for preset in PRESETS.values():
        assert not set(house_seeds(preset, "train")) & set(house_seeds(preset, "val"))
    assert len(house_seeds(PRESETS["mp3d-like"], "train")) == 56
    assert len(house_seeds(PRESETS["mp3d-like"], "val")) == 11


def test_episode_json_round_trip(tiny_split, tmp_path):
    episodes, houses, _ = tiny_split
    doc = episodes_to_json(episodes, houses, TINY, "train")
    path = save_episodes(tmp_path / "train.json", doc)
    loaded, cfg, raw = load_episodes(path)
    assert loaded == episodes
    assert cfg == TINY.house
    row = raw["episodes"][0]
    for key in ("episode_id", "scene_id", "start_position", "start_rotation", "object_category", "info", "goals"):
        assert key in row
    goals = raw["goals_by_category"][goals_key(row["scene_id"], row["object_category"])]
    assert goals and all(g["object_category"] == row["object_category"] for g in goals)
    # Habitat frame: y up, quaternion of unit norm.
    assert row["start_position"][1] == 0.0
    assert abs(np.linalg.norm(row["start_rotation"]) - 1) < 1e-6


def test_load_episodes_names_bad_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(ValueError, match="bad.json"):
        load_episodes(bad)
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="bad.json"):
        load_episodes(bad)
    bad.write_text(json.dumps({"format": "ovgjax-objectnav", "house_config": {}, "episodes": [{}]}))
    with pytest.raises(ValueError, match="malformed"):
        load_episodes(bad)


BAD_EPISODES = [
    ("info.start_xy_heading", [float("nan"), 1.0, 0.0], "non-finite"),
    ("info.start_xy_heading", [1.0, 2.0], "list of 3 numbers"),
    ("object_category", "unicorn", "unknown object_category 'unicorn'"),
    ("info.geodesic_distance", -1.0, "geodesic_distance must be a finite number >= 0"),
    ("goals_by_category", None, "no goals: neither"),
    ("goals", [{"object_category": "chair", "position": [0, 0, "x"]}], "goal 0"),
    ("goals", [{"position": [0, 0, 0], "view_points": [{"iou": None}]}], "goal 0 view point 0 has no agent_state"),
    ("info.house_seed", "three", "house_seed must be an integer"),
]


@pytest.mark.parametrize("key,value,message", BAD_EPISODES, ids=[f"{k}={v}" for k, v, _ in BAD_EPISODES])
def test_episode_files_are_checked(tiny_split, tmp_path, key, value, message):
    episodes, houses, _ = tiny_split
    doc = episodes_to_json(episodes[:3], houses, TINY, "train")
    row = doc["episodes"][1]
    if key == "goals_by_category":  # a scene file name whose goals the file does not hold
        row["scene_id"] += ".glb"
    elif key.startswith("info."):
        row["info"][key[5:]] = value
    else:
        row[key] = value
    path = save_episodes(tmp_path / "bad.json", doc)
    with pytest.raises(ValueError, match=rf"bad\.json: episode '{episodes[1].episode_id}': .*{message[:30]}"):
        load_episodes(path)


def test_habitat_layout_gzip_and_starts_inside_their_houses(tiny_split, tmp_path):
    from ovgjax.scene.habitat import check_in_houses

    episodes, houses, _ = tiny_split
    doc = episodes_to_json(episodes, houses, TINY, "train")
    # Habitat's own layout: no ovgjax fields, the house from scene_id, the pose from position and quaternion.
    for row in doc["episodes"]:
        del row["info"]["house_seed"], row["info"]["start_xy_heading"]
    del doc["house_config"], doc["format"]
    loaded, cfg, _ = load_episodes(save_episodes(tmp_path / "habitat.json.gz", doc), TINY.house)
    assert (tmp_path / "habitat.json.gz").read_bytes()[:2] == b"\x1f\x8b" and cfg == TINY.house
    for a, b in zip(loaded, episodes):
        assert (a.episode_id, a.house_seed, a.goal_category) == (b.episode_id, b.house_seed, b.goal_category)
        np.testing.assert_allclose(a.start_xy, b.start_xy, atol=1e-9)
        assert abs(np.angle(np.exp(1j * (a.start_heading_rad - b.start_heading_rad)))) < 1e-9
    with pytest.raises(ValueError, match="no house_config"):
        load_episodes(tmp_path / "habitat.json.gz")
    check_in_houses(loaded, houses, "habitat.json.gz")
    e = loaded[0]
    grids = houses[e.house_seed].grids
    wall = grids.transform.cell_to_world(np.argwhere(~grids.navigable)[0])
    absent = next(c for c in range(len(GOAL_CATEGORIES)) if c not in houses[e.house_seed].fields.categories)
    for change, message in (
        (dict(start_xy=(1e9, 0.0)), "outside the house"),
        (dict(start_xy=(float(wall[0]), float(wall[1]))), "not a navigable cell"),
        (dict(goal_category=absent), "holds no"),
    ):
        bad = [e.__class__(**{**e.__dict__, **change})]
        with pytest.raises(ValueError, match=rf"habitat\.json\.gz: episode '{e.episode_id}' .*{message}"):
            check_in_houses(bad, houses, "habitat.json.gz")


def test_stratify_draws_equal_bins_spread_over_houses():
    def ep(i, house, d):
        return Episode(f"e{i}", house, (0.0, 0.0), 0.0, 0, d)

    # Near: 6 (3 per house), mid: 3, far: 2 (one at exactly 10 m: the bins' low edges are inclusive).
    near = [ep(i, i % 2, 1.0 + i * 0.5) for i in range(6)]
    mid = [ep(10 + i, 0, 5.0 + i) for i in range(3)]
    far = [ep(20, 1, 10.0), ep(21, 0, 14.0)]
    episodes = near + mid + far
    assert [distance_bin(e.geodesic_distance_m) for e in (near[0], mid[0], far[0])] == ["< 5 m", "5-10 m", ">= 10 m"]
    picked = stratify(episodes, 6)
    assert [distance_bin(e.geodesic_distance_m) for e in picked] == ["< 5 m", "5-10 m", ">= 10 m"] * 2
    assert {e.house_seed for e in picked[::3]} == {0, 1}  # within a bin, spread over the houses
    assert len(stratify(episodes)) == 6  # as full as the smallest bin
    with pytest.raises(ValueError, match=r">= 10 m: 2\); at most 6 can be drawn equally"):
        stratify(episodes, 9)
    with pytest.raises(ValueError, match="cannot stratify 2 episodes"):
        stratify(episodes, 2)
    with pytest.raises(ValueError, match="cannot stratify"):
        stratify(near + mid)  # no far episode at all


# habitat-lab's attrs classes are the contract of the ObjectNav v1 layout (habitat-lab 0.3,
# habitat/core/dataset.py Episode, habitat/tasks/nav/nav.py NavigationEpisode and NavigationGoal,
# habitat/tasks/nav/object_nav_task.py ObjectGoalNavEpisode, ObjectGoal and ObjectViewLocation,
# habitat/core/simulator.py AgentState): (fields, the required ones).
HABITAT_EPISODE = (
    {
        "episode_id",
        "scene_id",
        "scene_dataset_config",
        "additional_obj_config_paths",
        "start_position",
        "start_rotation",
        "info",
        "goals",
        "start_room",
        "shortest_paths",
        "object_category",
    },
    {"episode_id", "scene_id", "start_position", "start_rotation", "goals"},
)
HABITAT_GOAL = (
    {
        "position",
        "radius",
        "object_id",
        "object_name",
        "object_name_id",
        "object_category",
        "room_id",
        "room_name",
        "view_points",
    },
    {"position", "object_id"},
)
HABITAT_VIEW = ({"agent_state", "iou"}, {"agent_state", "iou"})
HABITAT_AGENT_STATE = ({"position", "rotation"}, {"position"})


def _fits(row: dict, contract, what: str) -> None:
    fields, required = contract
    assert set(row) <= fields, f"{what}: fields habitat-lab rejects: {set(row) - fields}"
    assert required <= set(row), f"{what}: missing {required - set(row)}"


def test_episode_files_follow_habitat_objectnav_v1(tiny_split, tmp_path):
    """What ObjectNavDatasetV1.from_json does with our file, step by step: the
    two category maps agree, every episode and goal constructs (its fields are
    the attrs classes'), each episode's goals are found by Habitat's key, and
    the goals carry view points inside the success region, facing the object."""
    episodes, houses, _ = tiny_split
    doc = episodes_to_json(episodes, houses, TINY, "train")
    # As Habitat ships them: gzipped JSON.
    doc = json.loads(gzip.decompress(save_episodes(tmp_path / "e.json.gz", doc).read_bytes()))
    a, b = doc["category_to_task_category_id"], doc["category_to_scene_annotation_category_id"]
    assert len(a) == len(b) and set(a) == set(b) == set(GOAL_CATEGORIES)
    for key, goals in doc["goals_by_category"].items():
        for goal in goals:
            _fits(goal, HABITAT_GOAL, key)
            assert isinstance(goal["object_id"], str) and goal["view_points"]
            for view in goal["view_points"]:
                _fits(view, HABITAT_VIEW, key)
                _fits(view["agent_state"], HABITAT_AGENT_STATE, key)
    for row in doc["episodes"]:
        _fits(row, HABITAT_EPISODE, row["episode_id"])
        # ObjectGoalNavEpisode.goals_key: the scene file's base name and the category.
        assert f"{row['scene_id'].rsplit('/', 1)[-1]}_{row['object_category']}" in doc["goals_by_category"]
    # The view points stand in the success region (ovgjax's frame: x, -z), look at their object,
    # and cover the region to Habitat's success distance.
    e = episodes[0]
    prep = houses[e.house_seed]
    region = prep.fields.success[list(prep.fields.categories).index(e.goal_category)]
    goals = doc["goals_by_category"][goals_key(scene_id(e.house_seed), GOAL_CATEGORIES[e.goal_category])]
    views = [(v["agent_state"], g["position"]) for g in goals for v in g["view_points"]]
    xy = np.array([[s["position"][0], -s["position"][2]] for s, _ in views])
    cells = prep.grids.transform.world_to_cell(xy)
    assert region[cells[:, 0], cells[:, 1]].all()
    from ovgjax.scene.raster import distance_to_mask_m

    chosen = np.zeros_like(region)
    chosen[cells[:, 0], cells[:, 1]] = True
    d = distance_to_mask_m(chosen, prep.grids.transform.cell_size_m)
    assert d[region].max() <= EPISODE.habitat_view_point_distance_m + 1e-6
    for (state, goal), (x, y) in zip(views[:50], xy[:50]):
        heading = 2 * np.arctan2(state["rotation"][1], state["rotation"][3]) + np.pi / 2
        to_goal = np.arctan2(-goal[2] - y, goal[0] - x)
        assert abs(np.angle(np.exp(1j * (heading - to_goal)))) < 1e-3


def test_the_distance_rule_scores_the_same_episodes(tiny_split):
    """``ovgjax eval --success distance``: the same episodes, each distance read from the
    1 m region's field, which holds the view-point region, so no distance grows."""
    from ovgjax.scene import under_success_rule

    episodes, houses, _ = tiny_split
    assert under_success_rule(episodes, houses, "view-points") == (episodes, houses)
    moved, by_distance = under_success_rule(episodes, houses, "distance")
    assert [(e.episode_id, e.start_xy, e.goal_category) for e in moved] == [
        (e.episode_id, e.start_xy, e.goal_category) for e in episodes
    ]
    assert all(a.geodesic_distance_m <= b.geodesic_distance_m + 1e-3 for a, b in zip(moved, episodes))
    assert any(a.geodesic_distance_m < b.geodesic_distance_m - 0.05 for a, b in zip(moved, episodes))
    prep = next(iter(by_distance.values()))
    assert np.array_equal(prep.fields.success, success_regions(prep.house, prep.grids, "distance")[1])
    with pytest.raises(ValueError, match="unknown success rule 'nearby'"):
        success_regions(prep.house, prep.grids, "nearby")
