"""Perception: MiniLM forward, tables, importer, encoder, psi, labels, detector."""

import dataclasses
import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ovgjax.config import GOAL_CATEGORIES, OBJECT_VALUE
from ovgjax.data import load_table
from ovgjax.ovg import OVGSpec, add_node, init, observe_visited
from ovgjax.perception import (
    CLEAN_SCENE,
    DETECTORS,
    DetectorSpec,
    commonsense_score,
    confirm,
    detect_goal,
    fold_report,
    forget,
    goal_tables,
    import_files,
    make_area_encoder,
    make_scene_encoder,
    no_sightings,
    node_features,
    object_value_labels,
    parse_line,
    room_distribution,
    text_table,
    vocabulary,
)
from ovgjax.perception.minilm import embed
from ovgjax.scene import PRESETS, prepare_house
from ovgjax.scene.arrays import scene_arrays
from ovgjax.scene.house import Box, House, Room
from ovgjax.scene.vocab import ROOM_TYPES, vocab
from ovgjax.sim.render import CameraSpec, View, panorama_headings, render_panorama, render_scene, render_view

FIXTURES = Path(__file__).parent / "fixtures"
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "commonsense_atlocation.json"
V = vocab()
TABLE = text_table()
GOALS = goal_tables(TABLE)


def test_jax_minilm_matches_sentence_transformers():
    ref = np.load(FIXTURES / "minilm_reference.npz")
    ours = embed([str(p) for p in ref["phrases"]])
    np.testing.assert_allclose(ours, ref["vectors"], atol=2e-5)


def test_text_table_covers_vocabulary_and_matches_the_model():
    vocab_phrases = vocabulary()
    assert set(vocab_phrases) <= set(TABLE.phrases)
    np.testing.assert_allclose(np.linalg.norm(TABLE.vectors, axis=1), 1.0, atol=1e-5)
    sample = ["toilet", "white ceramic tiles", "living room", "bathroom"]
    np.testing.assert_allclose(TABLE.rows(sample), embed(sample), atol=2e-5)
    with pytest.raises(KeyError, match="text table"):
        TABLE["no such phrase"]


def test_parse_line_layouts(tmp_path):
    assert parse_line("toilet\tAtLocation\tthe bathroom") == ("toilet", "bathroom", 0.0)
    assert parse_line("AtLocation\tcouch\tlive room") == ("couch", "living room", 0.0)
    row = '/a/[x]\t/r/AtLocation\t/c/en/bed\t/c/en/bedroom\t{"weight": 2.5}'
    assert parse_line(row) == ("bed", "bedroom", 2.5)
    assert parse_line("bed\tUsedFor\tsleep") is None
    bad = tmp_path / "kb.tsv"
    bad.write_text("toilet\tAtLocation\tbathroom\nbroken line\n")
    with pytest.raises(ValueError, match=r"kb.tsv:2"):
        import_files([bad], {"toilet": "toilet"})


def test_importer_folds_places_onto_room_types(tmp_path):
    """One row per assertion (the same tuple in two files counts once, at its
    largest weight), ConceptNet weights as given (1 without), places folded
    onto room types, places that name no room dropped, weights summing to 1."""
    atomic = tmp_path / "atomic.tsv"
    atomic.write_text(
        "toilet\tAtLocation\tbathroom\ntoilet\tAtLocation\ta bathroom\ntoilet\tAtLocation\tstadium\n"
        "toilet\tAtLocation\tmotel room\ncommode\tAtLocation\tpost office\ntoilet\tAtLocation\thouse\n"
        "bed\tAtLocation\tbedrom\nbed\tAtLocation\tkitchen or bathroom\n"
    )
    conceptnet = tmp_path / "assertions.tsv"
    conceptnet.write_text(
        '/a/1\t/r/AtLocation\t/c/en/toilet\t/c/en/bathroom\t{"weight": 3.0}\n'
        '/a/2\t/r/AtLocation\t/c/en/bed\t/c/en/dresser\t{"weight": 2.0}\n'
    )
    heads = {"toilet": "toilet", "commode": "toilet", "bed": "bed"}
    table = import_files([atomic, conceptnet], heads)
    # toilet: bathroom 3 (the ATOMIC row and the weighted edge are one assertion), motel room -> bedroom 1.
    assert table["toilet"] == [("bathroom", pytest.approx(0.75, abs=1e-4)), ("bedroom", pytest.approx(0.25, abs=1e-4))]
    # bed: "bedrom" mended to bedroom 1, a dresser is bedroom furniture 2, "kitchen or bathroom" split 0.5 / 0.5.
    assert table["bed"] == [
        ("bedroom", pytest.approx(0.75, abs=1e-4)),
        ("bathroom", pytest.approx(0.125, abs=1e-4)),
        ("kitchen", pytest.approx(0.125, abs=1e-4)),
    ]
    assert table["sofa"] == []
    counts = fold_report([atomic, conceptnet], heads)
    assert counts["toilet"]._asdict() == dict(assertions=5, folded=2, generic=1, dropped=2, weight=4.0)
    assert room_distribution(table["toilet"]) == {"bathroom": 0.75, "bedroom": 0.25}


def test_shipped_prior_speaks_of_the_rooms_of_a_home():
    """The shipped table: every category's places are room types of the
    houses (or, where the knowledge base is silent, the object's own name),
    weights summing to 1, largest first."""
    doc = load_table("commonsense.json")
    names = {r.replace("_", " ") for r in ROOM_TYPES}
    for cat in GOAL_CATEGORIES:
        places = doc["locations"][cat]
        assert abs(sum(w for _, w in places) - 1) < 1e-3
        assert [w for _, w in places] == sorted((w for _, w in places), reverse=True)
        if cat in doc["fallback_to_name"]:
            assert places == [[cat.replace("_", " "), 1.0]]
        else:
            assert {p for p, _ in places} <= names, cat
    assert doc["locations"]["bed"][0][0] == "bedroom" and doc["locations"]["toilet"][0][0] == "bathroom"


@pytest.mark.skipif(not SHARED.is_file(), reason="the shared AtLocation extract is not beside this checkout")
def test_importer_rebuilds_the_shipped_table_from_the_extract(tmp_path):
    import runpy

    out = tmp_path / "commonsense.json"
    script = Path(__file__).resolve().parents[1] / "experiments" / "build_commonsense.py"
    mod = runpy.run_path(str(script))
    mod["main"](["--extract", str(SHARED), "--out", str(out)])
    assert json.loads(out.read_text())["locations"] == load_table("commonsense.json")["locations"]


def _view(sem, mat, depth=None, room=None):
    sem, mat = jnp.asarray(sem, jnp.int32), jnp.asarray(mat, jnp.int32)
    depth = jnp.ones(sem.shape, jnp.float32) if depth is None else jnp.asarray(depth, jnp.float32)
    room = jnp.where(sem >= 0, 0, -1) if room is None else jnp.asarray(room, jnp.int32)
    return View(jnp.zeros((*sem.shape, 3), jnp.uint8), depth, sem, jnp.zeros_like(sem), mat, room)


def _unit(x):
    return x / np.linalg.norm(x)


def test_area_encoder_is_the_area_weighted_mean():
    sem = np.full((4, 8), V.floor_id)
    mat = np.full((4, 8), V.material_id("white ceramic tiles"))
    sem[:, :2] = V.class_id("toilet")  # a quarter toilet, the rest tiled floor
    enc = make_area_encoder(TABLE)
    out = np.asarray(enc(_view(sem, mat), jax.random.key(0)))
    expected = 0.25 * TABLE["toilet"] + 0.75 * TABLE["white ceramic tiles"]
    np.testing.assert_allclose(out, expected / np.linalg.norm(expected), atol=1e-5)
    noisy = np.asarray(make_area_encoder(TABLE, noise_std=0.1)(_view(sem, mat), jax.random.key(0)))
    assert abs(np.linalg.norm(noisy) - 1) < 1e-5 and 0.5 < noisy @ out < 0.999
    dropped = make_area_encoder(TABLE, class_dropout=1.0)(_view(sem, mat), jax.random.key(0))
    assert np.all(np.asarray(dropped) == 0)
    empty = enc(_view(np.full((4, 8), -1), np.full((4, 8), -1)), jax.random.key(0))
    assert np.all(np.asarray(empty) == 0)


def test_scene_encoder_weighs_room_objects_and_surfaces_as_units():
    """Without its error model the feature is unit(room + objects + 0.25
    surfaces), each part a unit vector: a goal of two pixels counts as fully
    as a large object, walls and floors do not drown it, and the room part
    is the pixels' shares by room type."""
    bath, bed = ROOM_TYPES.index("bathroom"), ROOM_TYPES.index("bedroom")
    sem = np.full((4, 8), V.wall_id)
    mat = np.full((4, 8), V.material_id("white wall tiles"))
    sem[0, :2] = V.class_id("toilet")  # 2 of 32 pixels
    sem[2:, 4:] = V.class_id("bathtub")  # 8 pixels
    room = np.full((4, 8), bath)
    room[:, 6:] = bed  # a quarter of the view looks into a bedroom
    out = np.asarray(make_scene_encoder(TABLE, CLEAN_SCENE)(_view(sem, mat, room=room), jax.random.key(0)))
    rooms = _unit(0.75 * TABLE["bathroom"] + 0.25 * TABLE["bedroom"])
    objects = _unit(TABLE["toilet"] + TABLE["bathtub"])
    expected = _unit(rooms + objects + 0.25 * TABLE["white wall tiles"])
    np.testing.assert_allclose(out, expected, atol=1e-5)
    # Every pixel of a class can go, the class with it: dropout 1 leaves no objects.
    gone = make_scene_encoder(TABLE, dataclasses.replace(CLEAN_SCENE, class_dropout=1.0))
    np.testing.assert_allclose(
        np.asarray(gone(_view(sem, mat, room=room), jax.random.key(0))),
        _unit(rooms + 0.25 * TABLE["white wall tiles"]),
        atol=1e-5,
    )
    empty = make_scene_encoder(TABLE)(_view(np.full((4, 8), -1), np.full((4, 8), -1)), jax.random.key(0))
    assert np.all(np.asarray(empty) == 0)


def test_scene_confusion_follows_its_rates():
    """Over 2,000 keys the room part is a wrong type at ``scene_confusion``
    in a view with objects and at ``bare_confusion`` in one of bare walls,
    within 4 standard errors; the wrong type is never the true one."""
    bath = ROOM_TYPES.index("bathroom")
    spec = dataclasses.replace(CLEAN_SCENE, scene_confusion=0.2, bare_confusion=0.7, object_weight=0.0)
    enc = jax.jit(jax.vmap(make_scene_encoder(TABLE, spec), in_axes=(None, 0)))
    rooms = np.asarray(TABLE.rows([r.replace("_", " ") for r in ROOM_TYPES]))
    keys = jax.random.split(jax.random.key(3), 2000)
    wall = V.material_id("white wall tiles")
    for has_object, rate in ((True, 0.2), (False, 0.7)):
        sem = np.full((4, 8), V.wall_id)
        if has_object:
            sem[0, 0] = V.class_id("toilet")
        feats = np.asarray(enc(_view(sem, np.full((4, 8), wall), room=np.full((4, 8), bath)), keys))
        surf = 0.25 * TABLE["white wall tiles"]
        # Which room's unit vector, plus the fixed surface part, gives each feature.
        guess = np.argmax(feats @ np.stack([_unit(r + surf) for r in rooms]).T, axis=1)
        wrong = float(np.mean(guess != bath))
        assert abs(wrong - rate) <= 4 * math.sqrt(rate * (1 - rate) / len(keys)), (has_object, wrong)


def _room_house(kind):
    """A 3 x 3 m bathroom or kitchen with its usual fittings."""
    w, hz = 1.5, 1.25
    if kind == "bathroom":
        floor, wall = "white ceramic tiles", "white wall tiles"
        objs = [("toilet", (1.2, 0.0)), ("bathtub", (0.0, 1.1)), ("sink", (-1.2, 0.0)), ("towel", (0.0, -1.3))]
    else:
        floor, wall = "terracotta tiles", "cream paint"
        objs = [("refrigerator", (1.1, 0.0)), ("oven", (0.0, 1.1)), ("counter", (-1.1, 0.0)), ("cabinet", (0.0, -1.2))]
    m = V.material_id
    boxes = [
        Box((w + 0.05, 0, hz), (0.05, w, hz), 0.0, V.wall_id, m(wall), 1, 0),
        Box((-w - 0.05, 0, hz), (0.05, w, hz), 0.0, V.wall_id, m(wall), 2, 0),
        Box((0, w + 0.05, hz), (w, 0.05, hz), 0.0, V.wall_id, m(wall), 3, 0),
        Box((0, -w - 0.05, hz), (w, 0.05, hz), 0.0, V.wall_id, m(wall), 4, 0),
        Box((0, 0, -0.025), (w, w, 0.025), 0.0, V.floor_id, m(floor), 5, 0),
        Box((0, 0, 2.525), (w, w, 0.025), 0.0, V.ceiling_id, m("white paint"), 6, 0),
    ]
    for i, (name, (x, y)) in enumerate(objs):
        spec = V.objects[name]
        boxes.append(Box((x, y, 0.45), (0.3, 0.3, 0.45), 0.0, spec.class_id, m(spec.material), 10 + i, 0))
    return House(0, (3.0, 3.0), [Room(kind, (-w, -w, w, w), floor, wall)], [], boxes)


def test_psi_prefers_a_bathroom_view_for_a_toilet():
    enc = make_scene_encoder(TABLE, CLEAN_SCENE)
    spec = OVGSpec(max_nodes=4, feat_dim=TABLE.dim)
    scores = {}
    for kind in ("bathroom", "kitchen"):
        scene = render_scene(scene_arrays(_room_house(kind), 16))
        pano = render_panorama(scene, jnp.zeros(2), jnp.float32(0.0), CameraSpec(width=16, height=24, hfov_deg=30.0))
        feats = jax.vmap(enc, in_axes=(0, None))(pano, jax.random.key(0))
        ovg = observe_visited(init(spec), jnp.int32(0), feats, panorama_headings(jnp.float32(0.0)), jnp.int32(0))
        psi = np.asarray(commonsense_score(ovg, GOALS, jnp.int32(GOAL_CATEGORIES.index("toilet"))))
        assert np.all(psi >= -1) and np.all(psi <= 1) and np.all(psi[1:] == 0)
        per = np.asarray(commonsense_score(ovg, GOALS, jnp.int32(10), per_phrase=True))
        assert per.shape == (4, 12, GOALS.phrase_emb.shape[1]) and np.all(np.abs(per) <= 1)
        scores[kind] = (psi[0].mean(), psi[0].max())
    # Higher on average, and clearly so for the views that show the fittings
    # (views of bare corners look alike in both rooms).
    assert scores["bathroom"][0] > scores["kitchen"][0], scores
    assert scores["bathroom"][1] > scores["kitchen"][1] + 0.1, scores


def test_node_features_shape_and_padding():
    spec = OVGSpec(max_nodes=6, feat_dim=TABLE.dim)
    ovg, _ = add_node(init(spec), jnp.array([1.0, 0.0]), 0.5, jnp.int32(1))
    theta = np.asarray(node_features(ovg, GOALS, jnp.int32(3)))
    d = TABLE.dim
    assert theta.shape == (6, 12 * d + 12 + 5 + d)
    assert np.all(theta[2:] == 0) and np.any(theta[:2] != 0)
    np.testing.assert_allclose(theta[1, 12 * d + 12 : 12 * d + 14], [1.0, 0.0])  # position
    assert theta[0, 12 * d + 14] == 1.0 and theta[1, 12 * d + 14] == 0.0  # visited flag
    np.testing.assert_allclose(theta[1, 12 * d + 15 : 12 * d + 17], [1.0, 1.0])  # from the start, from node 0
    np.testing.assert_allclose(theta[1, -d:], TABLE["cabinet"], atol=1e-6)


def test_object_values_equal_the_geodesic_field_at_the_nearest_free_cell():
    prep = prepare_house(1_000_000, PRESETS["tiny"].house)
    t = prep.grids.transform
    cat = int(prep.fields.categories[0])
    field = prep.fields.field(cat)
    free = np.isfinite(field)
    k = int(round(OBJECT_VALUE.snap_m / t.cell_size_m))
    near_free = np.zeros_like(free)  # blocked cells with a reachable cell within snap_m
    rows, cols = np.nonzero(free)
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            near_free[np.clip(rows + dr, 0, free.shape[0] - 1), np.clip(cols + dc, 0, free.shape[1] - 1)] = True
    cells = np.concatenate(
        [np.argwhere(free)[::997][:6], np.argwhere(near_free & ~free)[::389][:4], np.argwhere(~near_free)[:1]]
    )
    start = np.array([*t.cell_to_world(cells[0]), 0.7], np.float32)
    spec = OVGSpec(max_nodes=16, feat_dim=4)
    ovg = init(spec)
    c, s = math.cos(-start[2]), math.sin(-start[2])
    for cell in cells[1:]:
        rel = t.cell_to_world(cell) - start[:2]
        ovg, _ = add_node(
            ovg, jnp.asarray([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]], jnp.float32), 0.01, jnp.int32(1)
        )
    v = np.asarray(object_value_labels(ovg, jnp.asarray(field), t.origin_xy, t.cell_size_m, jnp.asarray(start))[0])

    def reference(cell):  # brute force: the finite cell of the window nearest to this cell's centre
        best = (np.inf, np.inf)
        for dr in range(-k, k + 1):
            for dc in range(-k, k + 1):
                r, q = cell[0] + dr, cell[1] + dc
                if 0 <= r < field.shape[0] and 0 <= q < field.shape[1] and free[r, q]:
                    best = min(best, (dr * dr + dc * dc, field[r, q]))
        return max(1 - best[1] / OBJECT_VALUE.d_max_m, 0) if np.isfinite(best[1]) else 0.0

    n = int(ovg.count)
    assert n == len(cells)  # the start node and one per further cell
    expected = [reference(cell) for cell in cells]
    np.testing.assert_allclose(v[:n], expected, atol=1e-5)
    assert all(e > 0 for e in expected[:-1]) and expected[-1] == 0.0  # snapped; too far from free space
    assert np.all(v[n:] == 0)


def test_goal_detector_finds_the_goal_at_its_median_depth():
    cam = CameraSpec(width=64, height=48)
    chair = V.class_id("chair")
    house = _room_house("kitchen")
    house.boxes.append(Box((1.0, 0.4, 0.45), (0.2, 0.2, 0.45), 0.0, chair, V.material_id("light wood"), 50, 0))
    scene = render_scene(scene_arrays(house, 16))
    view = render_view(scene, jnp.array([-0.5, 0.4, 0.0]), cam)
    det = detect_goal(view, jnp.int32(chair), cam, jax.random.key(0))
    assert bool(det.found) and int(det.area) >= 20
    # The chair's front face is 1.3 m ahead, straight on.
    np.testing.assert_allclose(np.asarray(det.point), [1.3, 0.0], atol=0.06)
    assert not bool(detect_goal(view, jnp.int32(chair), cam, jax.random.key(0), miss_rate=1.0).found)
    assert not bool(detect_goal(view, jnp.int32(chair), cam, jax.random.key(0), max_range_m=1.0).found)
    assert not bool(detect_goal(view, jnp.int32(chair), cam, jax.random.key(0), min_area_px=10_000).found)
    toilet = jnp.int32(V.class_id("toilet"))
    assert not bool(detect_goal(view, toilet, cam, jax.random.key(0)).found)
    fp = detect_goal(view, toilet, cam, jax.random.key(0), false_positive_rate=1.0)
    assert bool(fp.found)


def test_detector_rates_hold_per_frame_and_a_miss_rate_of_1_never_triggers():
    """On constructed views at 2 m, one showing the goal (a chair) and one
    showing only another goal-category object (a toilet): over 2,000 frames
    (their own random keys) the share of misses and of false positives lies
    within 4 standard errors of the rates; miss rate 1 never reports the goal
    and false-positive rate 0 never reports the other object."""
    cam = CameraSpec(width=16, height=12)
    chair, toilet = V.class_id("chair"), V.class_id("toilet")

    def view_of(cls):
        sem = np.full((12, 16), -1, np.int32)
        sem[4:10, 4:12] = cls
        return View(
            jnp.zeros((12, 16, 3), jnp.uint8),
            jnp.full((12, 16), 2.0, jnp.float32),
            jnp.asarray(sem),
            jnp.asarray((sem >= 0).astype(np.int32)),
            jnp.full((12, 16), -1, jnp.int32),
            jnp.full((12, 16), -1, jnp.int32),
        )

    keys = jax.random.split(jax.random.key(1), 2000)
    spec = DETECTORS["realistic"]
    n, goal, other = len(keys), view_of(chair), view_of(toilet)

    def share(view, **kw):
        det = jax.vmap(lambda k: detect_goal(view, jnp.int32(chair), cam, k, **{**spec.frame_kw(), **kw}))(keys)
        # The record says which reports were false: every one in a view without the goal, none beside it.
        assert np.array_equal(np.asarray(det.false_positive), np.asarray(det.found) & (view is not goal))
        return float(np.mean(np.asarray(det.found)))

    for rate, measured in ((spec.miss_rate, 1 - share(goal)), (0.5, 1 - share(goal, miss_rate=0.5))):
        assert abs(measured - rate) <= 4 * math.sqrt(rate * (1 - rate) / n), (rate, measured)
    fp = spec.false_positive_rate
    assert abs(share(other) - fp) <= 4 * math.sqrt(fp * (1 - fp) / n), share(other)
    assert share(goal, miss_rate=1.0) == 0.0 and share(other, false_positive_rate=0.0) == 0.0


def test_a_panorama_is_one_frame_for_the_detectors_rates():
    """Twelve views, each showing another goal-category object (a toilet): the
    false-positive share over 2,000 panoramas is the per-frame rate (not
    1 - (1 - rate)^12 = 21.5%). With the goal (a chair) in view 3, the chair
    is reported whenever it is not missed, once per panorama at the miss rate,
    turned to view 3's bearing (90 degrees left)."""
    from ovgjax.nav.ovgnav import detect_panorama

    cam = CameraSpec(width=8, height=12, hfov_deg=30.0)
    chair, toilet = V.class_id("chair"), V.class_id("toilet")
    sem = np.full((12, 12, 8), -1, np.int32)
    sem[:, 2:10, 1:7] = toilet
    with_goal = sem.copy()
    with_goal[3, 3:9, 2:6] = chair

    def pano(s):
        return View(
            jnp.zeros((12, 12, 8, 3), jnp.uint8),
            jnp.full((12, 12, 8), 2.0, jnp.float32),
            jnp.asarray(s),
            jnp.asarray((s >= 0).astype(np.int32)),
            jnp.full((12, 12, 8), -1, jnp.int32),
            jnp.full((12, 12, 8), -1, jnp.int32),
        )

    spec = DETECTORS["realistic"]
    keys = jax.random.split(jax.random.key(2), 2000)
    n = len(keys)

    def run(p):
        return jax.vmap(lambda k: detect_panorama(p, jnp.int32(chair), cam, k, spec, 16 * 12))(keys)

    blank = run(pano(sem))
    fp = spec.false_positive_rate
    share = float(np.mean(np.asarray(blank.found)))
    assert abs(share - fp) <= 4 * math.sqrt(fp * (1 - fp) / n), share
    assert np.array_equal(np.asarray(blank.false_positive), np.asarray(blank.found))
    seen = run(pano(with_goal))
    true = np.asarray(seen.found) & ~np.asarray(seen.false_positive)
    miss = spec.miss_rate
    assert abs((1 - true.mean()) - miss) <= 4 * math.sqrt(miss * (1 - miss) / n), true.mean()
    # A false report only where the chair was missed, at most at the per-frame rate of those.
    assert np.asarray(seen.false_positive).mean() <= 2 * fp * miss + 4 * math.sqrt(fp * miss / n)
    point = np.asarray(seen.point)[true]
    np.testing.assert_allclose(np.arctan2(point[:, 1], point[:, 0]), np.pi / 2, atol=0.15)


def test_consistency_rule_needs_k_detections_of_one_place():
    """Three detections within 1 m of each other confirm a place on the third;
    one 3 m away is another place and starts at 1; a frame without a detection
    counts for nothing; a last mile given up there needs three again; with
    one confirmation every detection is taken at once."""
    spec = DetectorSpec(confirmations=3, merge_m=1.0)
    s = no_sightings()
    steps = [((0.0, 0.0), True), ((0.4, 0.1), True), ((3.0, 0.0), True), ((9.0, 9.0), False), ((0.2, -0.3), True)]
    confirmed = []
    for xy, found in steps:
        s, ok = confirm(s, jnp.bool_(found), jnp.array(xy, jnp.float32), spec)
        confirmed.append(bool(ok))
    assert confirmed == [False, False, False, False, True]
    assert sorted(np.asarray(s.count).tolist()) == [0, 0, 1, 3]
    s = forget(s, jnp.array([0.2, -0.3]), spec, jnp.bool_(True))
    assert sorted(np.asarray(s.count).tolist()) == [0, 0, 0, 1]  # the place 3 m away stays
    s, ok = confirm(s, jnp.bool_(True), jnp.array([0.1, 0.0]), spec)
    assert not bool(ok)
    once = DetectorSpec(confirmations=1)
    _, ok = confirm(no_sightings(), jnp.bool_(True), jnp.zeros(2), once)
    _, not_found = confirm(no_sightings(), jnp.bool_(False), jnp.zeros(2), once)
    assert bool(ok) and not bool(not_found)
    with pytest.raises(ValueError, match="rates must lie in"):
        DetectorSpec(miss_rate=1.5)
