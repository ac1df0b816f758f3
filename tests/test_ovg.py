"""The OVG core: expansion against constructed scenes, merging, placeholders, overflow."""

import math

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ovgjax.config import AGENT
from ovgjax.ovg import (
    LocalMapSpec,
    OVGSpec,
    add_node,
    expand,
    init,
    local_map,
    observe_candidates,
    observe_visited,
    placeholder_index,
    visit,
)
from ovgjax.scene.arrays import rasterise, scene_arrays
from ovgjax.scene.house import Box, House, Room
from ovgjax.scene.raster import distance_to_mask_m
from ovgjax.scene.vocab import vocab
from ovgjax.sim.render import CameraSpec, render_scene, render_view

V = vocab()
MAT = V.material_id("white paint")
CAM = CameraSpec(width=64, height=48)
MAP = LocalMapSpec(map_cells=64)
SPEC = OVGSpec(max_nodes=16, feat_dim=8)


def _house(obstacles):
    """A 6 x 6 m room around the origin with extra wall-like boxes."""
    w, hz = 3.0, 1.25
    boxes = [
        Box((w + 0.05, 0, hz), (0.05, w, hz), 0.0, V.wall_id, MAT, 1, 0),
        Box((-w - 0.05, 0, hz), (0.05, w, hz), 0.0, V.wall_id, MAT, 2, 0),
        Box((0, w + 0.05, hz), (w, 0.05, hz), 0.0, V.wall_id, MAT, 3, 0),
        Box((0, -w - 0.05, hz), (w, 0.05, hz), 0.0, V.wall_id, MAT, 4, 0),
        Box((0, 0, -0.025), (w, w, 0.025), 0.0, V.floor_id, MAT, 5, 0),
        Box((0, 0, 2.525), (w, w, 0.025), 0.0, V.ceiling_id, MAT, 6, 0),
    ]
    for i, (c, h) in enumerate(obstacles):
        boxes.append(Box((c[0], c[1], 0.6), (h[0], h[1], 0.6), 0.0, V.wall_id, MAT, 10 + i, 0))
    house = House(
        seed=0,
        size_m=(6.0, 6.0),
        rooms=[Room("office", (-w, -w, w, w), "grey carpet", "white paint")],
        doors=[],
        boxes=boxes,
    )
    return house


def _expand_at(house, pose):
    scene = render_scene(scene_arrays(house, 32))
    view = render_view(scene, jnp.asarray(pose, jnp.float32), CAM)
    lmap = local_map(view.depth, CAM, MAP)
    ovg = init(SPEC, jnp.asarray(pose[:2], jnp.float32))
    ovg, added = expand(ovg, SPEC, lmap, MAP, jnp.float32(pose[2]), jnp.int32(1))
    return ovg, np.asarray(added)


def _check_clear(house, ovg, start):
    """Every node is navigable and reachable in a straight line from the start."""
    grids = rasterise(house)
    t = grids.transform
    clearance = distance_to_mask_m(grids.obstacle, t.cell_size_m)
    for p in np.asarray(ovg.pos)[np.asarray(ovg.valid)]:
        for s in np.linspace(0, 1, 40):
            q = np.asarray(start) + s * (p - np.asarray(start))
            cell = t.world_to_cell(q)
            assert clearance[tuple(cell)] > AGENT.radius_m - 0.05, f"node {p} crosses an obstacle at {q}"


def test_open_room_adds_all_three_candidates():
    house = _house([])
    ovg, added = _expand_at(house, (-1.0, 0.0, 0.0))
    assert np.all(added >= 0) and int(ovg.count) == 4
    pos = np.asarray(ovg.pos)[added]
    np.testing.assert_allclose(np.linalg.norm(pos - [-1.0, 0.0], axis=1), 1.0, atol=1e-5)
    angles = np.degrees(np.arctan2(pos[:, 1], pos[:, 0] + 1.0))
    np.testing.assert_allclose(np.sort(angles), [-30, 0, 30], atol=1e-3)
    e = np.asarray(ovg.edges)
    assert np.all(e[0, added] > 0) and np.all(e[added, 0] == e[0, added])
    _check_clear(house, ovg, (-1.0, 0.0))


def test_wall_ahead_blocks_every_candidate():
    house = _house([((0.7, 0.0), (0.05, 2.5))])  # a wall 0.65 m ahead
    ovg, added = _expand_at(house, (0.0, 0.0, 0.0))
    assert np.all(added == -1) and int(ovg.count) == 1


def test_pillar_blocks_only_the_straight_candidate():
    house = _house([((0.8, 0.0), (0.15, 0.15))])
    ovg, added = _expand_at(house, (0.0, 0.0, 0.0))
    assert added[1] == -1 and added[0] >= 0 and added[2] >= 0
    _check_clear(house, ovg, (0.0, 0.0))


def test_vmapped_expansion_equals_single():
    house = _house([((0.8, 0.3), (0.15, 0.3)), ((-1.5, -1.0), (0.4, 0.2))])
    scene = render_scene(scene_arrays(house, 32))
    rng = np.random.default_rng(0)
    poses = np.c_[rng.uniform(-2, 2, (64, 2)), rng.uniform(-np.pi, np.pi, 64)].astype(np.float32)

    def one(pose):
        view = render_view(scene, pose, CAM)
        lmap = local_map(view.depth, CAM, MAP)
        g = init(SPEC, pose[:2])
        return expand(g, SPEC, lmap, MAP, pose[2], jnp.int32(1))

    batched, added_b = jax.jit(jax.vmap(one))(jnp.asarray(poses))
    for i in range(0, 64, 9):
        single, added = one(jnp.asarray(poses[i]))
        np.testing.assert_array_equal(np.asarray(added_b[i]), np.asarray(added))
        np.testing.assert_allclose(np.asarray(batched.pos[i]), np.asarray(single.pos), atol=1e-6)
        # The same edges; their lengths to float rounding (the two are compiled differently).
        np.testing.assert_array_equal(np.asarray(batched.edges[i]) > 0, np.asarray(single.edges) > 0)
        np.testing.assert_allclose(np.asarray(batched.edges[i]), np.asarray(single.edges), atol=1e-6)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_merging_keeps_nodes_apart(seed):
    rng = np.random.default_rng(seed)
    ovg = init(OVGSpec(max_nodes=64, feat_dim=4))
    add = jax.jit(lambda g, xy: add_node(g, xy, 0.5, jnp.int32(1)))
    for xy in rng.uniform(-3, 3, (40, 2)).astype(np.float32):
        ovg, i = add(ovg, xy)
        assert int(i) >= 0
        assert np.linalg.norm(np.asarray(ovg.pos[int(i)]) - xy) < 0.5 or int(i) == int(ovg.count) - 1
    pos = np.asarray(ovg.pos)[np.asarray(ovg.valid)]
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(len(pos)) * 9
    assert d.min() >= 0.5


def test_an_arrival_prefers_the_reached_node_within_the_merge_radius():
    """An agent that reaches its subgoal arrives at that node, even where
    another node is nearer; beyond the merge radius, or with no valid node
    preferred, the nearest node within it is reused as before."""
    ovg = init(OVGSpec(max_nodes=8, feat_dim=4))
    for xy in ([0.0, 0.0], [0.45, 0.0], [3.0, 0.0]):
        ovg, _ = add_node(ovg, jnp.array(xy), 0.3, jnp.int32(1))
    here = jnp.array([0.2, 0.0])  # 0.20 m from node 0, 0.25 m from node 1
    assert int(add_node(ovg, here, 0.5, jnp.int32(2))[1]) == 0
    assert int(add_node(ovg, here, 0.5, jnp.int32(2), prefer=jnp.int32(1))[1]) == 1
    assert int(add_node(ovg, here, 0.5, jnp.int32(2), prefer=jnp.int32(2))[1]) == 0  # 2.8 m away
    assert int(add_node(ovg, here, 0.5, jnp.int32(2), prefer=jnp.int32(5))[1]) == 0  # not a node
    grown, i = add_node(ovg, jnp.array([1.5, 0.0]), 0.5, jnp.int32(2), prefer=jnp.int32(1))
    assert int(i) == 3 and int(grown.count) == 4


def test_overflow_is_counted():
    spec = OVGSpec(max_nodes=4, feat_dim=4)
    ovg = init(spec)
    for k in range(6):
        ovg, i = add_node(ovg, jnp.array([k + 1.0, 0.0]), 0.5, jnp.int32(k))
        assert (int(i) == -1) == (k >= 3)
    assert int(ovg.count) == 4 and int(ovg.overflow) == 3
    assert np.asarray(ovg.valid).all()


def test_visited_placeholders_follow_global_heading():
    ovg = init(SPEC)
    feats = jnp.asarray(np.random.default_rng(1).normal(size=(12, SPEC.feat_dim)), jnp.float32)
    offset = math.radians(60)  # view k looks at 60 + 30 k degrees
    headings = offset + jnp.arange(12) * math.radians(30)
    ovg = observe_visited(ovg, jnp.int32(0), feats, headings, jnp.int32(3))
    for k in range(12):
        slot = (k + 2) % 12
        np.testing.assert_allclose(np.asarray(ovg.feat[0, slot]), np.asarray(feats[k]))
    assert np.asarray(ovg.observed[0]).all() and np.all(np.asarray(ovg.obs_time[0]) == 3)
    assert int(placeholder_index(jnp.float32(math.radians(-30)))) == 11


def test_candidate_gets_only_the_view_looking_at_it():
    ovg = init(SPEC)
    ovg, a = add_node(ovg, jnp.array([0.0, 1.0]), 0.5, jnp.int32(1))  # due 90 deg
    ovg, b = add_node(ovg, jnp.array([-1.0, 0.0]), 0.5, jnp.int32(1))  # due 180 deg
    feats = jnp.asarray(np.random.default_rng(2).normal(size=(12, SPEC.feat_dim)), jnp.float32)
    headings = jnp.arange(12) * math.radians(30)
    ovg = observe_candidates(ovg, jnp.stack([a, b, jnp.int32(-1)]), feats, headings, jnp.int32(2))
    obs = np.asarray(ovg.observed)
    assert obs[int(a)].sum() == 1 and obs[int(a), 3]
    assert obs[int(b)].sum() == 1 and obs[int(b), 6]
    np.testing.assert_allclose(np.asarray(ovg.feat[int(a), 3]), np.asarray(feats[3]))
    assert not obs[0].any()  # the current (visited) node is not touched
    # Visiting a node marks it and moves the agent there.
    ovg = visit(ovg, a)
    assert int(ovg.current) == int(a) and bool(ovg.visited[int(a)])
