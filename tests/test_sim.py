"""Simulator: motion, contacts, ray-cast sensors, panorama, batching, noise."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from ovgjax.config import ACTIONS, ACTUATION_NOISE, AGENT, DEPTH_NOISE
from ovgjax.scene.arrays import boxes_to_arrays
from ovgjax.scene.vocab import vocab
from ovgjax.sim import (
    CameraSpec,
    PhysicsConfig,
    SimConfig,
    SimParams,
    load_scene,
    load_scenes,
    make_sim,
)
from ovgjax.sim.noise import actuation_noise, redwood_depth

MAX_BOXES = 32
CFG = SimConfig(
    physics=PhysicsConfig(max_physics_boxes=64, contact_boxes=16),
    camera=CameraSpec(width=32, height=24),
    panorama_view=CameraSpec(width=8, height=12, hfov_deg=30.0),
    render_chunk=16,
    max_boxes=MAX_BOXES,
)
V = vocab()
WALL_MAT = V.material_id("white paint")


def _room(extra=()):
    """A 6 x 6 m room centred on the origin (walls 0.1 m thick) plus boxes."""
    w, hz = 3.0, 1.25
    boxes = [
        ((w + 0.05, 0, hz), (0.05, w, hz), 0.0, V.wall_id, WALL_MAT, 1),  # east, face x = 3
        ((-w - 0.05, 0, hz), (0.05, w, hz), 0.0, V.wall_id, WALL_MAT, 2),  # west
        ((0, w + 0.05, hz), (w, 0.05, hz), 0.0, V.wall_id, WALL_MAT, 3),  # north
        ((0, -w - 0.05, hz), (w, 0.05, hz), 0.0, V.wall_id, WALL_MAT, 4),  # south
        ((0, 0, -0.025), (w, w, 0.025), 0.0, V.floor_id, WALL_MAT, 5),
        ((0, 0, 2.525), (w, w, 0.025), 0.0, V.ceiling_id, WALL_MAT, 6),
    ]
    return boxes_to_arrays(boxes + list(extra), MAX_BOXES)


@pytest.fixture(scope="module")
def sim():
    s = make_sim(CFG)
    return s, jax.jit(s.reset), jax.jit(s.step), jax.jit(s.observe)


N_BATCH = 16  # one batch size for every batched test here: one compile of each batched function


@pytest.fixture(scope="module")
def batched(sim):
    s = sim[0]
    return jax.jit(jax.vmap(s.reset)), jax.jit(jax.vmap(s.step)), jax.jit(jax.vmap(s.observe))


def _run(sim, scene, pose, actions, params=None, seed=0):
    _, reset, step, _ = sim
    state = reset(scene, jnp.asarray(pose, jnp.float32), params or SimParams.clean())
    key = jax.random.key(seed)
    for a in actions:
        key, sub = jax.random.split(key)
        state, _ = step(state, jnp.int32(a), sub)
    return state


def test_forward_and_turn_are_exact_without_noise(sim):
    scene = load_scene(_room(), CFG)
    s = _run(sim, scene, (0.0, 0.0, 0.4), [ACTIONS.move_forward])
    np.testing.assert_allclose(np.asarray(s.pose[:2]), [0.25 * math.cos(0.4), 0.25 * math.sin(0.4)], atol=1e-3)
    assert abs(float(s.travelled_m) - 0.25) < 1e-3 and not bool(s.collided)
    s = _run(sim, scene, (0.0, 0.0, 0.4), [ACTIONS.turn_left])
    assert abs(float(s.pose[2]) - (0.4 + math.radians(30))) < math.radians(0.5)
    np.testing.assert_allclose(np.asarray(s.pose[:2]), [0, 0], atol=1e-3)
    s = _run(sim, scene, (0.0, 0.0, 0.4), [ACTIONS.turn_right, ACTIONS.turn_right, ACTIONS.stop])
    assert abs(float(s.pose[2]) - (0.4 - math.radians(60))) < math.radians(0.5)
    assert int(s.steps) == 3


def test_wall_stops_the_base(sim):
    scene = load_scene(_room(), CFG)
    s = _run(sim, scene, (1.5, 0.0, 0.0), [ACTIONS.move_forward] * 10)
    # The wall face is at x = 3; the base's centre stays a radius away (1.5 cm give).
    assert float(s.pose[0]) <= 3.0 - AGENT.radius_m + 0.015
    assert float(s.pose[0]) >= 3.0 - AGENT.radius_m - 0.03
    assert bool(s.collided)


@pytest.mark.parametrize("heading_deg", [20, 45, 70])
def test_no_tunnelling_into_a_corner(sim, heading_deg):
    scene = load_scene(_room(), CFG)
    s = _run(sim, scene, (2.0, 2.0, math.radians(heading_deg)), [ACTIONS.move_forward] * 12)
    x, y = float(s.pose[0]), float(s.pose[1])
    assert x <= 3.0 - AGENT.radius_m + 0.015 and y <= 3.0 - AGENT.radius_m + 0.015
    assert np.all(np.isfinite(np.asarray(s.pose)))


def test_slides_along_a_wall(sim):
    scene = load_scene(_room(), CFG)
    s = _run(sim, scene, (2.7, 0.0, math.radians(45)), [ACTIONS.move_forward] * 4)
    # Pushed diagonally into the east wall it keeps moving north.
    assert float(s.pose[1]) > 0.4
    assert float(s.pose[0]) <= 3.0 - AGENT.radius_m + 0.015


def test_solver_settings_stay_within_the_contacts_own_sensitivity(batched):
    """The project's physics against MuJoCo's 100 / 50 solver with every
    piece of the house in the model: a batch wandering into walls and a
    pillar (25 pieces, of which the project's model of an action holds the
    16 nearest the base here) ends where the converged solver puts it, to
    within what a 1 mm change of the start does to the converged solver
    itself (sliding contact is chaotic; 6 / 6 iterations is 50x further off).
    The project's solver is the module's batched step (``CFG``, 16 contact
    boxes), compiled once for the batched tests."""
    scene = load_scene(_room([((1.0, 0.5, 0.5), (0.3, 0.3, 0.5), 0.3, V.wall_id, WALL_MAT, 7)]), CFG)
    assert int(scene.physics.valid.sum()) > CFG.physics.contact_boxes
    b = N_BATCH
    rng = np.random.default_rng(0)
    actions = rng.choice([ACTIONS.move_forward] * 5 + [ACTIONS.turn_left, ACTIONS.turn_right], size=(30, b))
    xy = rng.uniform(-2.5, 2.5, (4 * b, 2))
    xy = xy[np.abs(xy - [1.0, 0.5]).max(1) > 0.7][:b]  # clear of the pillar
    starts = np.column_stack([xy, rng.uniform(-np.pi, np.pi, b)]).astype(np.float32)
    scenes = jax.tree_util.tree_map(lambda x: jnp.stack([x] * b), scene)
    params = SimParams(jnp.zeros(b), jnp.zeros(b))

    def runner(reset, step):  # one compiled reset and step per simulator, for all of its runs
        keys = jax.random.split(jax.random.key(0), b)

        def final(shift=0.0):
            state = reset(scenes, jnp.asarray(starts) + jnp.array([shift, 0.0, 0.0]), params)
            touched = 0
            for a in actions:
                state, _ = step(state, jnp.asarray(a, jnp.int32), keys)
                touched += int(state.collided.sum())
            return np.asarray(state.pose[:, :2]), touched

        return final

    every_piece = dataclasses.replace(CFG.physics, solver_iterations=100, ls_iterations=50, contact_boxes=0)
    converged_sim = make_sim(dataclasses.replace(CFG, physics=every_piece))
    converged = runner(jax.jit(jax.vmap(converged_sim.reset)), jax.jit(jax.vmap(converged_sim.step)))
    ref, touched = converged()
    assert touched > 60  # the batch spends much of its time in contact
    own = np.abs(runner(*batched[:2])()[0] - ref).mean()
    nudged = np.abs(converged(shift=1e-3)[0] - ref).mean()
    print(f"mean |dxy|: project's solver {own * 100:.3f} cm, converged from a 1 mm shifted start {nudged * 100:.3f} cm")
    assert own <= 2 * nudged, (own, nudged)
    assert np.abs(ref).max() < 3.0  # still inside the room


def test_depth_and_segmentation_match_analytic(sim):
    box = ((1.5, 0.0, 0.5), (0.25, 0.25, 0.5), 0.0, V.class_id("chair"), WALL_MAT, 77)
    scene = load_scene(_room([box]), CFG)
    _, reset, _, observe = sim
    state = reset(scene, jnp.array([0.0, 0.0, 0.0]), SimParams.clean())
    obs = observe(state, jax.random.key(0))
    depth, inst, sem = map(np.asarray, (obs.front.depth, obs.front.instance, obs.front.semantic))
    h, w = depth.shape
    # The chair's front face at x = 1.25 fills the image centre below the camera.
    centre_low = (h // 2 + 2, w // 2)
    assert inst[centre_low] == 77 and sem[centre_low] == V.class_id("chair")
    np.testing.assert_allclose(depth[centre_low], 1.25, atol=1e-4)
    # Top rows look past the chair at the east wall's face x = 3 (planar depth).
    assert inst[0, w // 2] in (1, 6)
    if inst[0, w // 2] == 1:
        np.testing.assert_allclose(depth[0, w // 2], 3.0, atol=1e-4)
    # Facing the west wall from x = 1: depth 4 on every wall pixel.
    state = reset(scene, jnp.array([1.0, 0.0, math.pi]), SimParams.clean())
    obs = observe(state, jax.random.key(0))
    wall = np.asarray(obs.front.instance) == 2
    # At 4 m the 79 deg view spans +-3.3 m, wider than the room: the outer
    # columns see the side walls; the central ones all see the west wall.
    assert wall[h // 2, 4:-4].all()
    np.testing.assert_allclose(np.asarray(obs.front.depth)[wall], 4.0, atol=1e-4)


@pytest.mark.parametrize("offset_deg", [0.0, 30.0, -60.0])
def test_panorama_view_k_looks_at_heading_30k(sim, offset_deg):
    # A marker box due +y (heading 90 deg) of the agent.
    marker = ((0.0, 2.0, 0.88), (0.2, 0.2, 0.3), 0.0, V.class_id("plant"), WALL_MAT, 55)
    scene = load_scene(_room([marker]), CFG)
    _, reset, _, observe = sim
    state = reset(scene, jnp.array([0.0, 0.0, math.radians(offset_deg)]), SimParams.clean())
    pano = observe(state, jax.random.key(0)).panorama
    inst = np.asarray(pano.instance)
    h, w = inst.shape[1:]
    k_expected = int(round((90.0 - offset_deg) / 30.0)) % 12
    seen = [k for k in range(12) if (inst[k, h // 2, w // 2 - 1 : w // 2 + 1] == 55).any()]
    assert seen == [k_expected]


def test_culled_ray_casting_equals_every_box_on_tiny_houses():
    """Each column's candidate boxes give the brute-force image bit for bit:
    depth, class, instance, material and RGB, on real houses; with few
    candidates a round (k at a time, nearest first) serves the pixels not yet
    certified, and with too few for any round the pixels left over fall back
    to the brute-force kernel: the hits agree every way."""
    from ovgjax.sim.render import View, _rotation_z, camera_rays, cast_rays, cast_view, render_view
    from ovgjax.testing import tiny_house_poses

    cam = CameraSpec(width=48, height=36)
    scenes, poses = tiny_house_poses(3, 6)
    scene = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *scenes)
    poses = jnp.asarray(poses, jnp.float32)
    views = {k: jax.jit(jax.vmap(lambda sc, p, k=k: render_view(sc, p, cam, 32, k)))(scene, poses) for k in (0, 16, 2)}
    for k in (16, 2):
        for name in View._fields:
            got, want = np.asarray(getattr(views[k], name)), np.asarray(getattr(views[0], name))
            np.testing.assert_array_equal(got, want, name)
    dirs_cam, _ = camera_rays(cam)

    def hits(sc, p, k, rounds):
        dirs = (jnp.asarray(dirs_cam) @ _rotation_z(p[2]).T).reshape(cam.height, cam.width, 3)
        origin = jnp.array([p[0], p[1], cam.mount_height_m])
        return cast_view(sc, origin, dirs, k, rounds=rounds), cast_rays(sc, origin, dirs.reshape(-1, 3))

    for k, rounds in ((16, 4), (2, 4), (1, 1)):
        (t, box, back), (t_ref, box_ref) = jax.jit(jax.vmap(lambda sc, p: hits(sc, p, k, rounds)))(scene, poses)
        np.testing.assert_array_equal(np.asarray(t), np.asarray(t_ref))
        np.testing.assert_array_equal(np.asarray(box), np.asarray(box_ref))
        back = np.asarray(back)
        if (k, rounds) == (1, 1):
            assert back.all()  # every view had pixels for the fallback
        elif k == 2:
            assert not back.all()  # the rounds served some views whole
        else:
            assert not back.any()


def test_batched_equals_single(sim, batched):
    _, reset, step, observe = sim
    b_reset, b_step, b_observe = batched
    extra = [
        [((1.0, 1.0, 0.4), (0.3, 0.2, 0.4), 0.3, V.class_id("table"), WALL_MAT, 9)],
        [((-1.0, 0.5, 0.4), (0.5, 0.2, 0.4), 1.0, V.class_id("sofa"), WALL_MAT, 9)],
        [],
    ]
    arrays = [_room(e) for e in extra]
    tile = np.arange(N_BATCH) % 3
    scenes = load_scenes([arrays[i] for i in tile], CFG)
    poses = jnp.array([[0.0, 0.0, 0.7], [0.5, 0.0, 2.0], [2.5, 2.5, 0.8]])[tile]
    params = jax.tree_util.tree_map(lambda x: jnp.stack([x] * N_BATCH), SimParams.noisy(1.0))
    acts = jnp.array([1, 1, 2], jnp.int32)[tile]
    keys = jax.random.split(jax.random.key(3), N_BATCH)
    st = b_reset(scenes, poses, params)
    st, _ = b_step(st, acts, keys)
    ob = b_observe(st, keys)
    for i in range(3):
        one = reset(load_scene(arrays[i], CFG), poses[i], SimParams.noisy(1.0))
        one, _ = step(one, acts[i], keys[i])
        o = observe(one, keys[i])
        np.testing.assert_allclose(np.asarray(st.pose[i]), np.asarray(one.pose), atol=1e-5)
        np.testing.assert_array_equal(np.asarray(ob.front.instance[i]), np.asarray(o.front.instance))
        np.testing.assert_allclose(np.asarray(ob.front.depth[i]), np.asarray(o.front.depth), atol=1e-5)


def test_step_does_not_recompile(sim):
    _, reset, step, _ = sim
    scene = load_scene(_room(), CFG)
    state = reset(scene, jnp.array([0.0, 0.0, 0.0]), SimParams.clean())
    state, _ = step(state, jnp.int32(1), jax.random.key(0))
    before = step._cache_size()
    for a in (2, 3, 0, 1):
        state, _ = step(state, jnp.int32(a), jax.random.key(a))
    assert step._cache_size() == before


def _truncnorm_moments(mean, var, k=3.0):
    sd = math.sqrt(var)
    dist = stats.truncnorm(-k, k, loc=mean, scale=sd)
    return dist.mean(), dist.var()


def test_actuation_noise_statistics():
    n = 20000
    keys = jax.random.split(jax.random.key(0), n)
    sample = jax.jit(jax.vmap(actuation_noise, in_axes=(0, None, None)))
    cfg = ACTUATION_NOISE
    for action, model, sign in (
        (ACTIONS.move_forward, cfg.forward, 1.0),
        (ACTIONS.turn_left, cfg.turn, 1.0),
        (ACTIONS.turn_right, cfg.turn, -1.0),
    ):
        trans, rot = map(np.asarray, sample(keys, jnp.int32(action), jnp.float32(1.0)))
        for axis in range(2):
            m, v = _truncnorm_moments(model.trans_mean_m[axis], model.trans_var_m2[axis])
            if action != ACTIONS.move_forward and axis == 0:
                continue  # turns clip forward noise at zero commanded translation
            assert abs(trans[:, axis].mean() - m) < 4 * math.sqrt(v / n)
            assert abs(trans[:, axis].var() / v - 1) < 0.05
        m, v = _truncnorm_moments(model.rot_mean_rad, model.rot_var_rad2)
        assert abs(sign * rot.mean() - m) < 4 * math.sqrt(v / n)
        assert abs(rot.var() / v - 1) < 0.05
        assert np.all(np.abs(rot - sign * model.rot_mean_rad) <= 3 * math.sqrt(model.rot_var_rad2) + 1e-6)
    trans, rot = map(np.asarray, sample(keys, jnp.int32(ACTIONS.stop), jnp.float32(1.0)))
    assert np.all(trans == 0) and np.all(rot == 0)
    trans, rot = map(np.asarray, sample(keys, jnp.int32(ACTIONS.move_forward), jnp.float32(0.0)))
    assert np.all(trans == 0) and np.all(rot == 0)


def test_noisy_forward_through_physics_matches_the_model(batched):
    b_reset, b_step, _ = batched
    n = N_BATCH
    scenes = load_scenes([_room()] * n, CFG)
    params = SimParams(jnp.ones(n), jnp.zeros(n))
    st = b_reset(scenes, jnp.zeros((n, 3)), params)
    keys = jax.random.split(jax.random.key(7), n)
    st, _ = b_step(st, jnp.full(n, ACTIONS.move_forward, jnp.int32), keys)
    m, v = _truncnorm_moments(ACTUATION_NOISE.forward.trans_mean_m[0], ACTUATION_NOISE.forward.trans_var_m2[0])
    fwd = np.asarray(st.pose[:, 0])
    assert abs(fwd.mean() - (0.25 + m)) < 4 * math.sqrt(v / n)
    # Each environment moved exactly what its own key's noise says.
    expected = np.asarray(
        jax.vmap(actuation_noise, in_axes=(0, None, None))(keys, jnp.int32(ACTIONS.move_forward), jnp.float32(1.0))[0]
    )
    np.testing.assert_allclose(fwd, 0.25 + expected[:, 0], atol=2e-3)


def test_redwood_depth_statistics():
    depth = jnp.full((200, 200), 2.0, jnp.float32)
    clean = redwood_depth(jax.random.key(0), depth, jnp.float32(0.0))
    np.testing.assert_array_equal(np.asarray(clean), np.asarray(depth))
    noisy = np.asarray(redwood_depth(jax.random.key(1), depth, jnp.float32(1.0)))
    cfg = DEPTH_NOISE
    disp = cfg.baseline_focal / noisy
    # Disparity = true + Gaussian(sigma), rounded to multiples of 1/q: the
    # exact law of the rounded Gaussian gives the mean and variance.
    q, mu, sd = cfg.quantisation, cfg.baseline_focal / 2.0, cfg.disparity_sigma
    levels = np.arange(np.floor((mu - 8 * sd) * q), np.ceil((mu + 8 * sd) * q) + 1) / q
    p = stats.norm.cdf((levels + 0.5 / q - mu) / sd) - stats.norm.cdf((levels - 0.5 / q - mu) / sd)
    mean = (p * levels).sum()
    var = (p * (levels - mean) ** 2).sum()
    assert abs(disp.mean() - mean) < 4 * math.sqrt(var / disp.size)
    assert abs(disp.var() / var - 1) < 0.05
    far = np.asarray(redwood_depth(jax.random.key(2), jnp.full((10, 10), 12.0), jnp.float32(1.0)))
    assert np.all(far == 0.0)
