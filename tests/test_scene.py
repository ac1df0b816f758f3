"""Procedural houses: reachability, determinism, priors, packing, episodes."""

import collections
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
    vocab,
)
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
    _, houses, _ = tiny_split
    prep = next(iter(houses.values()))
    cat = int(prep.fields.categories[0])
    from ovgjax.scene.raster import distance_to_mask_m, fill_box

    fp = np.zeros(prep.grids.navigable.shape, np.uint8)
    for b in prep.house.objects():
        if b.class_id == cat:
            fill_box(fp, prep.grids.transform, b.centre[:2], b.half[:2], b.yaw)
    d = distance_to_mask_m(fp.astype(bool), prep.grids.transform.cell_size_m)
    succ = prep.fields.success[0]
    assert np.all(d[succ] <= EPISODE.success_distance_m + 1e-6)
    assert np.all(succ[(d <= EPISODE.success_distance_m) & prep.grids.navigable])


def test_train_and_val_houses_disjoint():
    from ovgjax.scene import house_seeds

    for preset in PRESETS.values():
        assert not set(house_seeds(preset, "train")) & set(house_seeds(preset, "val"))
    assert len(house_seeds(PRESETS["mp3d-like"], "train")) == 56
    assert len(house_seeds(PRESETS["mp3d-like"], "val")) == 11


def test_episode_json_round_trip(tiny_split, tmp_path):
    episodes, houses, _ = tiny_split
    doc = episodes_to_json(episodes, {s: p.house for s, p in houses.items()}, TINY, "train")
    path = save_episodes(tmp_path / "train.json", doc)
    loaded, cfg, raw = load_episodes(path)
    assert loaded == episodes
    assert cfg == TINY.house
    row = raw["episodes"][0]
    for key in ("episode_id", "scene_id", "start_position", "start_rotation", "object_category", "info", "goals"):
        assert key in row
    assert row["goals"] and all(g["object_category"] == row["object_category"] for g in row["goals"])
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
    ("start_xy_heading", [float("nan"), 1.0, 0.0], "non-finite"),
    ("start_xy_heading", [1.0, 2.0], "list of 3 numbers"),
    ("object_category", "unicorn", "unknown object_category 'unicorn'"),
    ("info", {"geodesic_distance": -1.0}, "geodesic_distance must be a finite number >= 0"),
    ("goals", [], "goals must be a non-empty list"),
    ("goals", [{"object_category": "chair", "position": [0, 0, "x"]}], "goal 0"),
    ("house_seed", "three", "house_seed must be an integer"),
]


@pytest.mark.parametrize("key,value,message", BAD_EPISODES, ids=[f"{k}={v}" for k, v, _ in BAD_EPISODES])
def test_episode_files_are_checked(tiny_split, tmp_path, key, value, message):
    episodes, houses, _ = tiny_split
    doc = episodes_to_json(episodes[:3], {s: p.house for s, p in houses.items()}, TINY, "train")
    doc["episodes"][1][key] = value
    path = save_episodes(tmp_path / "bad.json", doc)
    with pytest.raises(ValueError, match=rf"bad\.json: episode '{episodes[1].episode_id}': .*{message[:30]}"):
        load_episodes(path)


def test_habitat_layout_gzip_and_starts_inside_their_houses(tiny_split, tmp_path):
    from ovgjax.scene.episodes import check_in_houses

    episodes, houses, _ = tiny_split
    doc = episodes_to_json(episodes, {s: p.house for s, p in houses.items()}, TINY, "train")
    # Habitat's own layout: no ovgjax fields, the house from scene_id, the pose from position and quaternion.
    for row in doc["episodes"]:
        del row["house_seed"], row["start_xy_heading"]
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
