"""The direction-ranking probe (``ovgjax.eval.signal``) and the prior's agreement table, on
constructed cases where the answer is known, and the probe's statistics against scipy."""

import numpy as np
import pytest
from scipy import stats

from ovgjax.config import GOAL_CATEGORIES, OBJECT_VALUE
from ovgjax.eval import signal as sg
from ovgjax.ovg.graph import OVGSpec
from ovgjax.scene import ROOM_TYPES, geodesic_fields, rasterise
from ovgjax.scene.episodes import PreparedHouse
from ovgjax.scene.house import Box, House, Room, room_shares
from ovgjax.scene.vocab import vocab
from ovgjax.testing import walled_room

V = vocab()
TOILET = GOAL_CATEGORIES.index("toilet")


def _corridor():
    """A 10 m x 2 m bathroom with a toilet at its +x end: from its middle,
    the directions along +x lead to the goal, those along -x away from it,
    and the walls 1 m to the sides leave the sideways directions under 1 m free."""
    boxes = walled_room(0.0, 0.0, 10.0, 2.0, V.material_id("white wall tiles"), V.material_id("marble"))
    boxes.append(Box((9.6, 1.0, 0.4), (0.3, 0.25, 0.4), 0.0, TOILET, V.material_id("white porcelain"), 6, 0))
    house = House(0, (10.0, 2.0), [Room("bathroom", (0.0, 0.0, 10.0, 2.0), "marble", "white wall tiles")], [], boxes)
    grids = rasterise(house)
    return PreparedHouse(house, grids, geodesic_fields(house, grids))


@pytest.fixture(scope="module")
def corridor():
    return _corridor()


def test_direction_values_read_the_field_where_the_agent_can_go(corridor):
    pose = np.array([[4.0, 1.0, 0.0, TOILET]], np.float32)  # facing +x, view k at k * 30 deg
    dv = sg.direction_values(corridor, pose)
    # Straight ahead and behind are free for the whole 3 m; 30 degrees off reaches the wall after
    # (1 - 0.18) / sin(30) = 1.64 m; 60 and 90 degrees off are under 1 m free: no direction.
    assert dv.valid[0, [0, 1, 11, 5, 6, 7]].all() and not dv.valid[0, [2, 3, 4, 8, 9, 10]].any()
    assert dv.free_m[0, 0] == pytest.approx(3.0) and dv.free_m[0, 6] == pytest.approx(3.0)
    assert 1.5 <= dv.free_m[0, 1] <= 1.7
    field = corridor.fields.field(TOILET)
    t = corridor.grids.transform

    def v_at(xy):
        r, c = t.world_to_cell(np.asarray(xy))
        return max(1 - field[r, c] / OBJECT_VALUE.d_max_m, 0)

    # The best reachable point: 3 m ahead towards the goal, 1 m behind (the nearest read) away from it.
    assert dv.value[0, 0] == pytest.approx(v_at([7.0, 1.0]), abs=1e-6)
    assert dv.value[0, 6] == pytest.approx(v_at([3.0, 1.0]), abs=1e-6)
    assert dv.value[0, 0] > dv.value[0, 1] > dv.value[0, 6] and np.all(dv.value[0, ~dv.valid[0]] == 0)


def test_nrs_of_cues_that_know_the_answer_and_of_those_that_do_not(corridor):
    pose = np.array([[4.0, 1.0, 0.0, TOILET]], np.float32)
    dv = sg.direction_values(corridor, pose)
    value, valid = dv.value[0], dv.valid[0]
    assert sg.pair_nrs(value, value, valid) == 1.0  # the truth ranks itself first
    n = valid.sum()
    assert sg.pair_nrs(-value, value, valid) == pytest.approx(1 / n)  # the worst direction
    assert sg.pair_nrs(np.zeros(12), value, valid) == pytest.approx(sg.random_pair_nrs(value, valid))
    # A uniform pick's expected NRS: the mean over the free directions of 1 - (better ones) / n.
    ranks = np.array([np.sum(value[valid] > v) for v in value[valid]])
    assert sg.random_pair_nrs(value, valid) == pytest.approx(np.mean(1 - ranks / n))
    # Scores on the blocked directions are never chosen.
    blocked = np.where(valid, 0.0, 10.0)
    assert sg.pair_nrs(blocked, value, valid) == pytest.approx(sg.random_pair_nrs(value, valid))
    assert np.isnan(sg.pair_nrs(value, value, np.zeros(12, bool)))


def test_the_goal_in_view_points_down_the_corridor(corridor):
    """Rendered: the toilet is in the views that face +x and in no other, so
    goal pixels rank the corridor's direction to it first."""
    from ovgjax.sim.env import sim_config

    cfg = sim_config(small=True)
    pose = np.array([[4.0, 1.0, 0.0, TOILET]], np.float32)
    views = sg.render_pairs(corridor, pose, cfg.panorama_view, 16, 0)
    pixels = (np.asarray(views.semantic)[0] == TOILET).sum((-1, -2))
    assert pixels[0] > 0 and pixels[6] == 0
    dv = sg.direction_values(corridor, pose)
    assert sg.pair_nrs(pixels.astype(float), dv.value[0], dv.valid[0]) == 1.0
    room = sg.view_room(views)
    assert np.all(room[0] == ROOM_TYPES.index("bathroom"))


def test_spearman_matches_scipy_and_skips_what_it_cannot_rank():
    rng = np.random.default_rng(0)
    for _ in range(20):
        s = np.round(rng.normal(size=12), 1)  # ties included
        v = np.round(rng.normal(size=12), 1)
        valid = rng.random(12) < 0.8
        if valid.sum() < 3:
            continue
        expected = stats.spearmanr(s[valid], v[valid]).statistic
        assert sg.pair_spearman(s, v, valid) == pytest.approx(expected, abs=1e-9)
    assert np.isnan(sg.pair_spearman(np.ones(12), np.arange(12.0), np.ones(12, bool)))
    assert np.isnan(sg.pair_spearman(np.arange(12.0), np.arange(12.0), np.arange(12) < 2))


def test_cluster_interval_resamples_houses_not_pairs():
    """Two houses whose pairs agree within but differ between: the interval
    spans the houses' means (not the tiny spread of 200 pairs)."""
    x = np.concatenate([np.full(100, 0.2), np.full(100, 0.6), [np.nan]])
    house = np.concatenate([np.zeros(100), np.ones(100), [0]])
    mean, lo, hi = sg.cluster_ci(x, house)
    assert mean == pytest.approx(0.4) and lo == pytest.approx(0.2) and hi == pytest.approx(0.6)


def test_first_decision_graph_is_what_the_agent_would_hold():
    spec = OVGSpec(max_nodes=16, feat_dim=4)
    feats = np.eye(4, dtype=np.float32)[np.arange(12) % 4] * (1 + np.arange(12)[:, None])
    valid = np.zeros(12, bool)
    valid[[0, 3, 7]] = True
    ovg, nodes = sg.first_decision_graph(feats, valid, spec)
    nodes = np.asarray(nodes)
    assert int(ovg.count) == 4 and np.all(nodes[~valid] == -1) and np.all(nodes[valid] > 0)
    assert np.asarray(ovg.observed)[0].all()  # the visited node holds its whole panorama
    heads = sg.view_headings()
    for k in (0, 3, 7):
        i = nodes[k]
        np.testing.assert_allclose(np.asarray(ovg.pos)[i], [np.cos(heads[k]), np.sin(heads[k])], atol=1e-5)
        assert np.asarray(ovg.edges)[0, i] == pytest.approx(1.0, abs=1e-5)
        # A candidate holds one view: the one that looks at it, in that heading's placeholder.
        observed = np.flatnonzero(np.asarray(ovg.observed)[i])
        assert observed.tolist() == [k]
        np.testing.assert_allclose(np.asarray(ovg.feat)[i, k], feats[k])


def test_linear_room_probe_reads_a_separable_feature():
    rng = np.random.default_rng(1)
    y = rng.integers(0, len(ROOM_TYPES), 400)
    x = np.eye(len(ROOM_TYPES))[y] + 0.05 * rng.normal(size=(400, len(ROOM_TYPES)))
    out = sg.linear_room_probe(x[:300], y[:300], x[300:], y[300:])
    assert out["accuracy"] == 1.0 and out["majority"] < 0.3 and out["test_views"] == 100
    noise = sg.linear_room_probe(rng.normal(size=(300, 8)), y[:300], rng.normal(size=(100, 8)), y[300:])
    assert noise["accuracy"] < 0.3


def test_prior_agreement_names_the_rooms_and_the_misses():
    shares = np.zeros((len(GOAL_CATEGORIES), len(ROOM_TYPES)))
    shares[:, ROOM_TYPES.index("kitchen")] = 0.6
    shares[:, ROOM_TYPES.index("bedroom")] = 0.3
    shares[:, ROOM_TYPES.index("garage")] = 0.1
    places = {c: [("garage", 0.7), ("kitchen", 0.3)] for c in GOAL_CATEGORIES}
    places["toilet"] = [("bedroom", 0.5), ("kitchen", 0.5)]
    places["picture"] = [("picture", 1.0)]  # the knowledge base was silent: no room type
    rows = {r["goal"]: r for r in sg.prior_agreement(places, shares)}
    assert rows["chair"]["first"] == "garage" and not rows["chair"]["agrees"]
    assert rows["toilet"]["first"] == "bedroom" and rows["toilet"]["agrees"]
    assert rows["toilet"]["houses_top2"] == ["kitchen", "bedroom"]
    assert rows["picture"]["first"] is None and not rows["picture"]["agrees"] and np.isnan(rows["picture"]["spearman"])
    prior = [0.0, 0.0, 0.3] + [0.0] * 6 + [0.7]  # in ROOM_TYPES order: kitchen third, garage last
    assert rows["chair"]["spearman"] == pytest.approx(stats.spearmanr(prior, shares[0]).statistic, abs=1e-9)


def test_room_shares_count_instances_by_their_room():
    house = _corridor().house
    house.rooms.append(Room("kitchen", (10.0, 0.0, 12.0, 2.0), "linoleum", "cream paint"))
    house.boxes.append(Box((11.0, 1.0, 0.4), (0.3, 0.25, 0.4), 0.0, TOILET, 0, 7, 1))
    shares = room_shares([house])
    assert shares[TOILET, ROOM_TYPES.index("bathroom")] == 0.5 and shares[TOILET, ROOM_TYPES.index("kitchen")] == 0.5
    assert shares.sum() == 1.0
