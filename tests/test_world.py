"""The world and its room-level bounds: the bound agents' values on constructed
houses, the house and episode levers of the calibrated preset, the world
statistics and the offline bound, the SR-by-distance chart."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ovgjax.config import GOAL_CATEGORIES
from ovgjax.eval.agents import RoomKnowledge, make_agents, room_inputs
from ovgjax.nav.values import RoomInputs, node_rooms, room_bound_values
from ovgjax.ovg import OVGSpec
from ovgjax.ovg.graph import init
from ovgjax.scene import PRESETS, generate_house
from ovgjax.scene.episodes import Episode, generate_split, prepare_house, sample_episodes
from ovgjax.scene.house import HouseConfig, _cap_goal_rooms
from ovgjax.scene.stats import _first_holding, goal_rooms, room_of, rooms_saved, unfavoured_share, world_stats

# Two rooms side by side, [0, 4] x [0, 3] and [4, 8] x [0, 3]; the goal is in the second.
ROOMS = RoomInputs(
    rect=jnp.array([[0.0, 0.0, 4.0, 3.0], [4.0, 0.0, 8.0, 3.0], [0.0, 0.0, 0.0, 0.0]]),
    valid=jnp.array([True, True, False]),
    holds=jnp.array([0.0, 1.0, 0.0]),
    share=jnp.array([0.7, 0.2, 0.0]),
)


def _ovg(points, start=(0.0, 0.0, 0.0)):
    """An OVG whose nodes stand at ``points`` (world, the start frame at ``start``)."""
    ovg = init(OVGSpec(max_nodes=len(points), feat_dim=4))
    start = jnp.asarray(start, jnp.float32)
    c, s = jnp.cos(-start[2]), jnp.sin(-start[2])
    rel = jnp.asarray(points, jnp.float32) - start[:2]
    local = jnp.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], -1)
    return ovg._replace(pos=local, valid=jnp.ones(len(points), bool)), start


def _inputs(start):
    from ovgjax.eval.agents import AgentInputs

    return AgentInputs(jnp.int32(3), start, jnp.zeros((2, 2)), jnp.int32(0), ROOMS)


def test_node_rooms_take_the_holding_rectangle_else_the_nearest():
    pts = jnp.array([[1.0, 1.0], [6.0, 2.0], [4.03, 1.5], [9.0, 1.0], [-0.5, 2.0]])
    np.testing.assert_array_equal(node_rooms(pts, ROOMS), [0, 1, 1, 1, 0])


def test_room_oracle_prefers_the_goal_room_and_prior_oracle_the_likely_type():
    # Nodes in room 0 (share 0.7, no goal) and room 1 (share 0.2, the goal); the start frame is
    # turned and moved, so the values must read world positions through it.
    ovg, start = _ovg([[1.0, 1.0], [2.0, 2.0], [5.0, 1.0], [7.0, 2.0]], start=(3.0, 1.0, 0.9))
    inputs = _inputs(start)
    room = room_bound_values("room-oracle")(ovg, inputs, jax.random.key(0))
    prior = room_bound_values("prior-oracle")(ovg, inputs, jax.random.key(0))
    assert room[2:].min() > room[:2].max()
    assert prior[:2].min() > prior[2:].max()
    np.testing.assert_allclose(room[2:], 1.0 + 0.5 * 0.2, atol=1e-3)
    np.testing.assert_allclose(prior[:2], 0.7, atol=1e-3)
    # Committed: ties within a room broken the same way at every decision, whatever the key.
    again = room_bound_values("room-oracle")(ovg, inputs, jax.random.key(7))
    np.testing.assert_array_equal(room, again)
    assert room[2] != room[3]
    with pytest.raises(ValueError, match="unknown room bound"):
        room_bound_values("rooms")


def test_room_path_oracle_values_candidates_by_the_doors_to_a_goal_room():
    """Four rooms in a row, 0-1-2-3 through three doors, the goal in room 3:
    the doors to a goal room count down along the row, and the room-path
    oracle ranks a candidate by them, whatever the prior says; no door to a
    goal room (room 4, cut off) ranks last."""
    from ovgjax.eval.agents import AgentInputs, door_hops

    hops = door_hops(5, [(0, 1), (2, 1), (2, 3)], np.array([False, False, False, True, False]))
    np.testing.assert_array_equal(hops, [3, 2, 1, 0, 5])
    rect = jnp.array([[4.0 * r, 0.0, 4.0 * r + 4.0, 3.0] for r in range(5)])
    rooms = RoomInputs(
        rect, jnp.ones(5, bool), jnp.array([0.0, 0.0, 0.0, 1.0, 0.0]), jnp.array([0.9, 0.5, 0.0, 0.1, 0.9]), hops
    )
    ovg, start = _ovg([[2.0 + 4.0 * r, 1.0] for r in range(5)], start=(2.0, 1.0, 0.4))
    inputs = AgentInputs(jnp.int32(3), start, jnp.zeros((2, 2)), jnp.int32(0), rooms)
    v = np.asarray(room_bound_values("room-path-oracle")(ovg, inputs, jax.random.key(0)))
    assert list(np.argsort(-v)) == [3, 2, 1, 0, 4]
    np.testing.assert_allclose(v[:4], [0.25 + 0.009, 1 / 3 + 0.005, 0.5, 1.001], atol=1e-3)


@pytest.fixture(scope="module")
def tiny_house():
    preset = PRESETS["tiny"]
    prep = prepare_house(0, preset.house)
    episodes = sample_episodes(prep, 12, preset, np.random.default_rng(0), "t-")
    return prep, episodes


def test_room_inputs_mark_the_rooms_that_hold_each_episodes_goal(tiny_house):
    prep, episodes = tiny_house
    prior = np.random.default_rng(1).random((len(GOAL_CATEGORIES), 10))
    rooms = room_inputs(episodes, RoomKnowledge({0: prep}, prior), slots=8)
    assert rooms.rect.shape == (len(episodes), 8, 4) and int(rooms.valid[0].sum()) == len(prep.house.rooms)
    for i, e in enumerate(episodes):
        holding, _ = goal_rooms(prep, e.goal_category)
        assert set(np.flatnonzero(np.asarray(rooms.holds[i]))) == holding
        doors = np.asarray(rooms.doors[i])
        assert set(np.flatnonzero(doors == 0)) == holding and (doors[len(prep.house.rooms) :] == 8).all()
        for a, b in (d.rooms for d in prep.house.doors):  # one door apart: at most one more door to the goal
            assert abs(doors[a] - doors[b]) <= 1
        from ovgjax.scene.vocab import ROOM_TYPES

        for r, room in enumerate(prep.house.rooms):
            assert float(rooms.share[i, r]) == pytest.approx(prior[e.goal_category, ROOM_TYPES.index(room.room_type)])
    with pytest.raises(ValueError, match="room slots"):
        room_inputs(episodes, RoomKnowledge({0: prep}, prior), slots=1)


def test_bound_agents_need_the_rooms():
    from ovgjax.perception.text import text_table
    from ovgjax.sim import CameraSpec, SimConfig

    cfg = SimConfig(camera=CameraSpec(width=8, height=6), panorama_view=CameraSpec(width=4, height=6, hfov_deg=30.0))
    table = text_table()
    with pytest.raises(ValueError, match="need the houses' rooms"):
        make_agents(["random", "room-oracle"], cfg, table, OVGSpec(max_nodes=8, feat_dim=table.dim), {})


def test_goal_room_cap_keeps_each_goal_in_few_rooms_and_draws_nothing_when_none_is_over():
    todo = [("chair", r, False) for r in range(10)] + [("bed", 1, False), ("bed", 1, False), ("lamp", 5, False)]
    rng = np.random.default_rng(0)
    capped = _cap_goal_rooms(rng, todo, n_rooms=20, share=0.1)
    assert len({r for n, r, _ in capped if n == "chair"}) == 2
    assert [t for t in capped if t[0] != "chair"] == todo[10:]  # under the cap, and no goal category: kept
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    assert _cap_goal_rooms(rng_a, todo, n_rooms=20, share=1.0) == todo
    assert rng_a.random() == rng_b.random()  # no draw: today's houses stay the same
    with pytest.raises(ValueError, match="goal_room_share"):
        HouseConfig(goal_room_share=0.0)


def test_the_calibrated_preset_has_mp3d_sized_houses_with_rare_goals():
    cfg = PRESETS["mp3d-like"].house
    # The calibrated world that docs/design.md ("The mp3d-like world") measured and names.
    assert (cfg.min_rooms, cfg.max_rooms, cfg.goal_room_share, PRESETS["mp3d-like"].geodesic_ratio) == (
        8,
        14,
        0.25,
        1.1,
    )
    for seed in (0, 1):
        house = generate_house(seed, cfg)
        n = len(house.rooms)
        assert cfg.min_rooms <= n <= cfg.max_rooms
        cap = max(1, round(cfg.goal_room_share * n))
        for c in range(len(GOAL_CATEGORIES)):
            assert len({b.room for b in house.objects() if b.class_id == c}) <= cap
    assert PRESETS["mp3d-like-v1"].house == HouseConfig()  # the earlier world, kept by name


def test_the_ratio_filter_drops_near_straight_episodes(tiny_house):
    prep, _ = tiny_house
    from ovgjax.scene.raster import distance_to_mask_m

    def ratios(preset):
        eps = sample_episodes(prep, 60, preset, np.random.default_rng(5), "r-")
        out = []
        for e in eps:
            k = int(np.flatnonzero(prep.fields.categories == e.goal_category)[0])
            r, c = prep.grids.transform.world_to_cell(np.array(e.start_xy))
            out.append(e.geodesic_distance_m / float(distance_to_mask_m(prep.fields.success[k], 0.05)[r, c]))
        return np.array(out)

    off = ratios(PRESETS["tiny"])
    on = ratios(dataclasses.replace(PRESETS["tiny"], geodesic_ratio=1.1))
    assert (off < 1.1).mean() > 0.3
    assert (on < 1.1).mean() < 0.5 * (off < 1.1).mean()


def test_first_holding_counts_the_rooms_searched_before_the_goal():
    assert _first_holding([(5, 1)]) == pytest.approx(2.0)  # 4 empty rooms, one goal room: 4 / 2
    assert _first_holding([(1, 1), (4, 0)]) == 0.0
    assert _first_holding([(3, 0), (2, 1)]) == pytest.approx(3.5)
    assert _first_holding([(2, 0)]) == 2.0


def test_world_stats_and_rooms_saved_on_a_split():
    episodes, houses, _ = generate_split(PRESETS["tiny"], "val", workers=2)
    assert (episodes, list(houses)) == (generate_split(PRESETS["tiny"], "val")[0], list(houses))
    s = world_stats(episodes, houses)
    assert s["episodes"] == len(episodes) and s["houses"] == len(houses)
    assert 3 <= s["rooms_min"] <= s["rooms_mean"] <= s["rooms_max"] <= 5
    assert 0 < s["goal_room_share"] <= 1 and s["goal_instances"] >= s["goal_rooms"] >= 1
    assert sum(s["distance_bins"].values()) == pytest.approx(1.0)
    starts = [room_of(houses[e.house_seed].house, e.start_xy) in goal_rooms(houses[e.house_seed], e.goal_category)[0]
              for e in episodes]  # fmt: skip
    assert s["goal_in_start_room"] == pytest.approx(np.mean(starts))
    # A prior that knows the answer saves every room random order wastes.
    exact = np.zeros((len(GOAL_CATEGORIES), 10))
    from ovgjax.scene.vocab import ROOM_TYPES

    for e in episodes:
        prep = houses[e.house_seed]
        for r in goal_rooms(prep, e.goal_category)[0]:
            exact[e.goal_category, ROOM_TYPES.index(prep.house.rooms[r].room_type)] = 1.0
    flat = rooms_saved(episodes, houses, np.zeros_like(exact))
    assert flat["rooms_saved"] == pytest.approx(0.0)
    best = rooms_saved(episodes, houses, exact)
    assert best["prior_order"] <= flat["prior_order"] and best["random_order"] == flat["random_order"]
    assert isinstance(episodes[0], Episode)


def test_unfavoured_share_counts_goal_instances_in_rooms_their_type_does_not_favour():
    from ovgjax.scene.house import Box, House, Room
    from ovgjax.scene.vocab import vocab

    v = vocab()
    rooms = [Room("bedroom", (0, 0, 4, 4), "oak", "white paint"), Room("bathroom", (4, 0, 6, 4), "tile", "white paint")]

    def box(name, room):
        return Box((1.0, 1.0, 0.3), (0.3, 0.3, 0.3), 0.0, v.class_id(name), 0, 0, room)

    # The bedroom favours beds (mean 1.0 in data/house_priors.json) and the bathroom toilets; a bed in
    # the bathroom is one its type does not favour; a mirror is no goal category and does not count.
    boxes = [box("bed", 0), box("bed", 0), box("bed", 1), box("toilet", 1), box("mirror", 1)]
    house = House(0, (6.0, 4.0), rooms, [], boxes)
    per_category, of_instances = unfavoured_share([house])
    assert per_category == pytest.approx((1 / 3 + 0) / 2)  # bed 1 of 3, toilet 0 of 1
    assert of_instances == pytest.approx(1 / 4)
    house.boxes.append(box("toilet", 0))  # a toilet in the bedroom
    assert unfavoured_share([house]) == pytest.approx(((1 / 3 + 1 / 2) / 2, 2 / 5))


def test_grouped_bars_write_a_png(tmp_path):
    import cv2

    from ovgjax.viz.charts import grouped_bars

    path = grouped_bars(
        tmp_path / "a.png", "t", ["< 5 m", "5-10 m"], ["a", "b", "c"], np.array([[10, 50], [20, np.nan], [90, 0]])
    )
    img = cv2.imread(str(path))
    assert img is not None and img.shape[0] == 360 and (img < 250).any()
    with pytest.raises(ValueError, match="do not match"):
        grouped_bars(tmp_path / "b.png", "t", ["x"], ["a", "b"], np.zeros((2, 2)))


def test_bench_world_writes_the_structure_of_the_smallest_world(tmp_path, capsys):
    """``ovgjax bench world --episodes 0`` on the tiny preset: the structure
    table and world.json, host only (the online part is eval's, tested there)."""
    import json

    from ovgjax.cli import main

    main(["bench", "world", "--preset", "tiny", "--episodes", "0", "--out", str(tmp_path / "w")])
    doc = json.loads((tmp_path / "w" / "world.json").read_text())
    assert doc["preset"] == "tiny" and "online" not in doc
    assert doc["structure"]["houses"] == 2 and doc["offline"]["rooms_saved"] >= 0
    assert "rooms saved by the prior's order" in capsys.readouterr().out
