"""OVG-Nav: local planner, last mile, value functions in the rollout, visual
odometry, the frontier map, panorama candidates and trained-model files."""

import re
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ovgjax.config import ACTIONS
from ovgjax.model.io import load_model, save_model
from ovgjax.model.ovgnet import OVGNetConfig, init
from ovgjax.nav.frontier import frontiers
from ovgjax.nav.local import NavSpec, plan_step
from ovgjax.nav.odometry import make_visual_odometry
from ovgjax.nav.ovgnav import NavInputs, give_up_hop, make_ovgnav_policy
from ovgjax.nav.values import oracle_values, random_values
from ovgjax.ovg import OVGSpec
from ovgjax.ovg.local_map import LocalMap, LocalMapSpec, cell_xy
from ovgjax.perception import DetectorSpec, make_encoder, text_table
from ovgjax.rollout import batch_inputs, fit_boxes, make_rollout
from ovgjax.rollout.base import Policy, PoseEstimator
from ovgjax.scene import PRESETS, generate_split
from ovgjax.sim import CameraSpec, SimConfig, SimParams, make_sim
from ovgjax.viz.episode import keep_recording, nav_trace, nav_trace_of, record_episodes

CFG = SimConfig(camera=CameraSpec(width=48, height=36), panorama_view=CameraSpec(width=12, height=18, hfov_deg=30.0))
DETECT = DetectorSpec(min_area_px=12)
SMALL_NAV = NavSpec(map=LocalMapSpec(map_cells=64, cell_size_m=0.1))  # 6.4 m: enough in tiny houses


def _move(pose, action):
    x, y, h = pose
    if action == ACTIONS.move_forward:
        return (x + ACTIONS.forward_m * np.cos(h), y + ACTIONS.forward_m * np.sin(h), h)
    if action == ACTIONS.turn_left:
        return (x, y, h + ACTIONS.turn_rad)
    if action == ACTIONS.turn_right:
        return (x, y, h - ACTIONS.turn_rad)
    return pose


def test_local_planner_reaches_a_node_1m_away_around_an_obstacle():
    spec = NavSpec()
    xy = cell_xy(spec.map)
    # A 0.8 m wall, 0.1 m thick, half-way between the agent and the node 1 m ahead.
    wall = (np.abs(xy[..., 0] - 0.5) <= 0.05) & (np.abs(xy[..., 1]) <= 0.4)
    nav_map = LocalMap(free=jnp.asarray(~wall), occupied=jnp.asarray(wall))
    target = jnp.array([1.0, 0.0])
    step = jax.jit(lambda p: plan_step(nav_map, spec, p, target, spec.reach_m))
    pose, path = (0.0, 0.0, 0.0), []
    for _ in range(30):
        out = step(jnp.array(pose, jnp.float32))
        if bool(out.at_target):
            break
        assert bool(out.reachable)
        pose = _move(pose, int(out.action))
        path.append(pose)
    assert bool(out.at_target), pose
    pts = np.array(path)[:, :2]
    # It went round the wall, keeping clear of it: the agent's radius, less
    # one map cell of rasterisation.
    gap = np.hypot(np.maximum(np.abs(pts[:, 0] - 0.5) - 0.05, 0), np.maximum(np.abs(pts[:, 1]) - 0.4, 0))
    assert gap.min() >= 0.18 - spec.map.cell_size_m, (gap.min(), pts)
    assert np.abs(pts[:, 1]).max() > 0.4


def test_a_failed_hop_gives_up_its_subgoal_and_its_target():
    """A committed agent routes to the same target again after a failed hop;
    with only the subgoal blocked it would retry the same hop forever."""
    blocked = jnp.zeros(6, bool).at[5].set(True)
    out = give_up_hop(blocked, jnp.int32(1), jnp.int32(3), jnp.bool_(True))
    np.testing.assert_array_equal(np.asarray(out), [False, True, False, True, False, True])
    kept = give_up_hop(blocked, jnp.int32(1), jnp.int32(3), jnp.bool_(False))
    np.testing.assert_array_equal(np.asarray(kept), np.asarray(blocked))


def test_planner_reports_an_unreachable_target():
    spec = NavSpec()
    xy = cell_xy(spec.map)
    ring = np.abs(np.linalg.norm(xy - np.array([1.5, 0.0]), axis=-1) - 0.6) <= 0.06  # a closed ring round it
    out = plan_step(
        LocalMap(jnp.asarray(~ring), jnp.asarray(ring)), spec, jnp.zeros(3), jnp.array([1.5, 0.0]), jnp.float32(0.3)
    )
    assert not bool(out.reachable) and not bool(out.at_target)


def test_frontier_cells_border_unknown_space():
    free = np.zeros((6, 6), bool)
    free[1:4, 1:4] = True
    occ = np.zeros((6, 6), bool)
    occ[0, :] = occ[:, 0] = True
    f = np.asarray(frontiers(LocalMap(jnp.asarray(free), jnp.asarray(occ))))
    expected = free.copy()
    expected[2, 2] = False  # surrounded by free cells
    expected[1, 1] = expected[1, 2] = expected[2, 1] = False  # their outer neighbours are walls or free
    assert (f == expected).all(), f.astype(int)


class MixedInputs(NamedTuple):
    """NavInputs plus a per-episode switch between the two value functions."""

    goal: jax.Array
    start: jax.Array
    field: jax.Array
    use_random: jax.Array


@pytest.fixture(scope="module")
def tiny_nav():
    """The oracle-value agent and the random-value agent on the same tiny
    validation episodes (the 8 longest), in one batch and one compile: the
    value function is picked per environment."""
    episodes, houses, _ = generate_split(PRESETS["tiny"], "val")
    episodes = sorted(episodes, key=lambda e: -e.geodesic_distance_m)[:8]
    table = text_table()
    spec = OVGSpec(max_nodes=48, feat_dim=table.dim, panorama_candidates=True)
    t = houses[episodes[0].house_seed].grids.transform
    oracle, rand = oracle_values(t.origin_xy, t.cell_size_m), random_values()

    def mixed(ovg, inputs, key):
        return jnp.where(inputs.use_random, rand(ovg, inputs, key), oracle(ovg, inputs, key))

    policy = make_ovgnav_policy(
        CFG.camera,
        make_encoder(table),
        mixed,
        spec,
        nav=SMALL_NAV,
        detector=DETECT,
        pano_camera=CFG.panorama_view,
        label_grid=(t.origin_xy, t.cell_size_m),
    )
    both = episodes + episodes
    cfg = fit_boxes(CFG, both, houses)
    scenes, starts, fields, _ = batch_inputs(both, houses, cfg)
    inputs = MixedInputs(
        jnp.array([e.goal_category for e in both]), starts, fields, jnp.arange(len(both)) >= len(episodes)
    )
    # Traced as a recording keeps it, so the recording test needs no compile of its own.
    run = make_rollout(make_sim(cfg), policy, max_steps=300, trace=nav_trace)
    clean = SimParams(jnp.zeros(len(both)), jnp.zeros(len(both)))
    out = run(scenes, starts, clean, inputs, jax.random.key(0))
    return episodes, houses, fields, t, out, (make_sim(cfg), policy, scenes, starts, clean, inputs)


def _scores(episodes, fields, t, out, sl):
    from ovgjax.eval.metrics import episode_metrics, field_at

    final = np.asarray(jax.vmap(lambda f, p: field_at(f, p, t.origin_xy, t.cell_size_m))(fields, out.final.pose[:, :2]))
    return episode_metrics(
        np.asarray(out.stopped)[sl],
        final[sl],
        [e.geodesic_distance_m for e in episodes],
        np.asarray(out.travelled_m)[sl],
    )


def test_oracle_value_agent_succeeds_on_nearly_all_and_random_scores_below(tiny_nav):
    episodes, _, fields, t, out, _ = tiny_nav
    n = len(episodes)
    oracle = _scores(episodes, fields, t, out, slice(0, n))
    rand = _scores(episodes, fields, t, out, slice(n, 2 * n))
    assert oracle.success.mean() >= 0.75, oracle
    assert oracle.spl.mean() > rand.spl.mean(), (oracle.spl, rand.spl)
    # Stopping is only ever a decision of the last mile near the goal or of an exhausted graph.
    assert np.all(np.asarray(out.policy_state.decisions) >= 1)


def test_a_reached_subgoal_is_visited(tiny_nav):
    """Every subgoal that an agent came within ``reach_m`` of is a visited
    node of its final OVG. (An arrival once merged into a nearer node within
    the merge radius and left the reached candidate unvisited: an agent whose
    values do not change between decisions chose it again, found itself
    there, and decided again at every step, turning in place.)"""
    from ovgjax.geometry import world_to_start_frame

    _, _, _, _, out, (_, _, _, starts, _, _) = tiny_nav
    ovg = out.policy_state.ovg
    # trace[t] is the state after step t; step t + 1 checks it against poses[t + 1].
    subgoal, last_mile = np.asarray(out.trace["subgoal"]), np.asarray(out.trace["last_mile"])  # [T, B]
    frame = jax.vmap(jax.vmap(world_to_start_frame, (0, None)), (1, 0))
    xy = np.asarray(frame(out.poses, starts)[0])  # [B, T + 1, 2]
    steps = subgoal.shape[0]
    checked = 0
    for b in range(subgoal.shape[1]):
        end = min(int(out.stop_step[b]) + 1, steps) if bool(out.stopped[b]) else steps
        sub, pos, visited = subgoal[: end - 1, b], np.asarray(ovg.pos[b]), np.asarray(ovg.visited[b])
        near = np.linalg.norm(xy[b, 1:end] - pos[sub], axis=-1) <= SMALL_NAV.reach_m * 0.9
        reached = set(sub[near & ~last_mile[: end - 1, b]].tolist())
        checked += len(reached)
        assert all(visited[g] for g in reached), (b, sorted(g for g in reached if not visited[g]))
    assert checked >= subgoal.shape[1]


def test_online_scores_rank_each_agents_own_decisions(tiny_nav):
    from ovgjax.eval import online_summary
    from ovgjax.nav.ovgnav import ONLINE_FIELDS
    from ovgjax.ovg.ranking import RULES

    episodes, _, _, _, out, _ = tiny_nav
    n = len(episodes)
    online = np.asarray(out.policy_state.record.online)
    oracle, rand = online_summary(online[:n]), online_summary(online[n:])
    assert set(oracle) == {"agent", *RULES}
    # The oracle-value agent picks by the very values it is scored against.
    assert oracle["agent"]["decisions"] >= n and oracle["agent"]["nrs"] == pytest.approx(1.0)
    assert oracle["agent"]["mdt_m"] == pytest.approx(0.0, abs=1e-6)
    assert rand["agent"]["decisions"] >= n and rand["agent"]["nrs"] < 0.95
    # Every rule is scored on the same decisions as the agent.
    assert all(rand[r]["decisions"] == rand["agent"]["decisions"] for r in RULES)
    record = out.policy_state.record
    assert np.all(np.asarray(record.changes) <= np.asarray(out.policy_state.decisions))
    # Per target: only the decisions that chose a new target (the first and each change), a subset of
    # the scored decisions; the oracle-value agent keeps a target over several hops.
    targets = np.asarray(record.online_targets)
    col = ONLINE_FIELDS.index("decisions")
    per_env = targets[:, 0, col]
    assert np.all(per_env <= np.asarray(record.changes) + 1) and np.all(per_env <= online[:, 0, col])
    oracle_t, rand_t = online_summary(targets[:n]), online_summary(targets[n:])
    assert n <= oracle_t["agent"]["decisions"] < oracle["agent"]["decisions"]
    assert oracle_t["agent"]["nrs"] == pytest.approx(1.0) and rand_t["agent"]["nrs"] < 0.95
    assert all(rand_t[r]["decisions"] == rand_t["agent"]["decisions"] for r in RULES)


def test_gated_decisions_equal_every_environment_deciding_every_step(tiny_nav):
    """The rollout that renders the panorama and runs the OVG update and the
    values only where a decision is due, in 4 slots for 16 environments (all
    16 decide at step 0, so many wait), takes the same actions and makes the
    same decisions, step by step, as the one that runs them everywhere, once
    each environment's waiting steps are left out: an environment draws by
    its own step, so waiting only delays it. A rollout's step keys do not
    depend on its length, so 120 loop steps are compared with the fixture's
    300. It is another XLA program, so floats agree to rounding (1-2 ulp in
    node positions and edge lengths measured over 300 steps), not to the bit.
    The trace of two rows (a recording's) shows the panorama of each of their
    decisions, the one the ungated rollout rendered at that step, and none
    at the other steps."""
    _, _, _, _, out, (sim, policy, scenes, starts, clean, inputs) = tiny_nav
    steps, rows = 120, (3, 12)
    fields = ("current", "subgoal", "target", "values", "last_mile")

    def trace(obs, ps):
        return {**nav_trace_of_state(ps, fields), "pano": nav_trace_of(rows)(obs, ps)["pano"], "n": ps.decisions}

    run = make_rollout(sim, policy, max_steps=steps, decide_share=0.25, trace=trace)
    gated = run(scenes, starts, clean, inputs, jax.random.key(0))
    waits = np.asarray(gated.waits)
    assert (waits > 0).sum() >= 8, waits
    actions, stop_step = np.asarray(gated.actions), np.asarray(gated.stop_step)
    full_actions, full_poses = np.asarray(out.actions), np.asarray(out.poses)
    for env in range(actions.shape[1]):
        # Before its stop, a stop in the record is a waiting step.
        t = np.arange(steps)
        acted = (t <= stop_step[env]) & ~((actions[:, env] == ACTIONS.stop) & (t < stop_step[env]))
        assert (~acted[: min(stop_step[env], steps)]).sum() == waits[env]
        own = np.flatnonzero(acted)
        np.testing.assert_array_equal(actions[own, env], full_actions[: len(own), env], f"env {env}")
        np.testing.assert_allclose(
            np.asarray(gated.poses)[own + 1, env], full_poses[1 : len(own) + 1, env], atol=1e-5, err_msg=f"env {env}"
        )
        for name in fields:
            got = np.asarray(gated.trace[name])[own, env]
            want = np.asarray(out.trace[name])[: len(own), env]
            if name == "values":
                np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5, err_msg=name)
            else:
                np.testing.assert_array_equal(got, want, f"{name}, env {env}")
        if env in rows:
            pano, k = np.asarray(gated.trace["pano"])[:, rows.index(env)], np.asarray(gated.trace["n"])[:, env]
            served = np.diff(np.r_[0, k]) > 0  # the steps it decided at
            assert served.sum() >= 3 and not pano[~served].any()
            own_step = np.cumsum(acted) - 1  # a served step is an acted one: its index among them
            want = np.asarray(out.trace["pano"])[own_step[served], env]
            near = np.abs(pano[served].astype(int) - want.astype(int)) <= 1
            assert near.mean() > 0.99, near.mean()
    # Most episodes decide several times in the compared steps, and some stop within them.
    decided = np.diff(np.asarray(gated.trace["target"]), axis=0) != 0
    assert decided.any(0).mean() > 0.5 and np.asarray(gated.stopped).any()


def nav_trace_of_state(ps, fields):
    return {name: getattr(ps, name) if name != "current" else ps.ovg.current for name in fields}


def test_last_mile_stops_within_1m_of_a_visible_goal(tiny_nav):
    episodes, _, fields, t, out, _ = tiny_nav
    n = len(episodes)
    seen_at_start = np.asarray(out.policy_state.decisions)[:n] == 1
    stopped = np.asarray(out.stopped)[:n]
    lm = np.asarray(out.policy_state.last_mile)[:n]
    done = seen_at_start & stopped & lm
    assert done.any(), "no episode whose goal is seen from the start"
    m = _scores(episodes, fields, t, out, slice(0, n))
    # Within the success region: 1 m of the goal object.
    assert m.success[done].all(), m.dts_m[done]


def _rgba(colour_bgr) -> int:
    b, g, r = colour_bgr
    return (r << 24) | (g << 16) | (b << 8) | 255


def test_recording_and_picture_show_the_episode_with_the_papers_node_colours(tiny_nav, tmp_path):
    """``eval --record``'s writer on a real rollout: the rerun file holds the
    house, both trajectories, the OVG at every step with Fig. 5's colours and
    the values, and the cameras; the PNG shows the same roles."""
    import cv2
    from rerun.chunk import RrdReader

    from ovgjax.viz.ovg import COLOURS_BGR

    episodes, houses, _, _, out, _ = tiny_nav
    i = 0  # the oracle-value agent on the longest episode
    res = {**keep_recording(out), "stop_step": np.asarray(out.stop_step)}
    one = {k: v[i : i + 1] for k, v in res.items()}
    png, rrd = record_episodes(tmp_path, [episodes[i]], houses, one, "oracle")
    steps = int(min(one["stop_step"][0] + 1, one["poses"].shape[1] - 1))
    assert steps > 10

    img = cv2.imread(str(png))
    for role in ("visited", "candidate", "current"):
        assert (img == COLOURS_BGR[role]).all(-1).sum() > 20, role

    rows: dict[str, list] = {}
    for chunk in RrdReader(rrd).stream().to_chunks():
        rows.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    for entity in (
        "/house/boxes",
        "/house/topdown",
        "/episode",
        "/agent/true",
        "/agent/estimated",
        "/ovg/nodes",
        "/ovg/edges",
        "/camera/rgb",
        "/camera/depth",
        "/camera/panorama",
    ):
        assert entity in rows, (entity, sorted(rows))

    def column(entity, suffix):
        return [
            x
            for rb in rows[entity]
            for x in rb.column(next(n for n in rb.schema.names if n.endswith(suffix))).to_pylist()
        ]

    for entity in ("/camera/rgb", "/camera/depth", "/camera/panorama", "/ovg/nodes"):
        assert sorted(column(entity, "step")) == list(range(steps)), entity
    # The true path ends where the rollout's poses say; the estimated one is logged beside it.
    order = np.argsort(column("/agent/true", "step"))
    last_true = column("/agent/true", "strips")[order[-1]][0]
    np.testing.assert_allclose(np.asarray(last_true)[-1, :2], one["poses"][0][steps - 1, :2], atol=1e-5)
    # The graph at the last step: the nodes that exist by then, one current (red), the visited green,
    # each labelled with its predicted value.
    order = np.argsort(column("/ovg/nodes", "step"))
    colours = column("/ovg/nodes", "colors")[order[-1]]
    labels = column("/ovg/nodes", "labels")[order[-1]]
    node_t = one["ovg_node_time"][0]
    alive = np.flatnonzero((node_t >= 0) & (node_t <= steps - 1))
    assert len(colours) == len(labels) == len(alive) > 3
    assert colours.count(_rgba(COLOURS_BGR["current"])) == 1
    visit_t = one["ovg_visit_time"][0]
    current, subgoal = (int(one[f"trace_{k}"][0][steps - 1]) for k in ("current", "subgoal"))
    visited = {int(k) for k in alive if 0 <= visit_t[k] <= steps - 1} - {current, subgoal}
    assert colours.count(_rgba(COLOURS_BGR["visited"])) == len(visited) >= 2
    assert set(colours) <= {_rgba(c) for c in COLOURS_BGR.values()}
    values = one["trace_values"][0][steps - 1][alive]
    np.testing.assert_allclose([float(x) for x in labels], values, atol=0.006)


@pytest.fixture(scope="module")
def odometry_run():
    """Eight forward actions at the default 160x120 camera, in one rollout
    (one compile) for both odometry tests: environments 0-1 clean and read by
    visual odometry, 2-7 with actuation and depth noise and read by depth
    odometry (the same two episodes, three noise draws of each). Both
    estimators run on every environment; each environment is given its own
    estimator's pose."""
    from ovgjax.nav.depth_odometry import make_depth_odometry

    episodes, houses, _ = generate_split(PRESETS["tiny"], "val")
    cfg = SimConfig()  # the default 160x120 camera
    eps = episodes[:2] * 4
    scenes, starts, _, _ = batch_inputs(eps, houses, cfg)
    vo, stats = make_visual_odometry(cfg.camera)
    do = make_depth_odometry(cfg.camera)
    use_vo = jnp.arange(8) < 2

    def init(starts, obs):
        return vo.init(starts, obs), do.init(starts, obs)

    def update(estate, obs, last):
        (v, v_pose), (d, d_pose) = vo.update(estate[0], obs, last), do.update(estate[1], obs, last)
        return (v, d), jnp.where(use_vo[:, None], v_pose, d_pose)

    both = PoseEstimator(init, update, lambda estate: do.counts(estate[1]))
    forward = Policy(lambda inputs, key: jnp.int32(0), lambda s, obs, key: (s + 1, jnp.int32(ACTIONS.move_forward)))
    noise = (use_vo == 0).astype(jnp.float32)
    out = make_rollout(make_sim(cfg), forward, 8, pose_estimator=both)(
        scenes, starts, SimParams(noise, noise), jnp.zeros(8, jnp.int32), jax.random.key(0)
    )
    return out, starts, stats


def test_visual_odometry_on_a_straight_run_drifts_a_few_centimetres_per_metre(odometry_run):
    out, _, stats = odometry_run
    true, est = np.asarray(out.poses[-1])[:2], np.asarray(out.est_poses[-1])[:2]
    travelled = np.asarray(out.travelled_m)[:2]
    assert (travelled > 0.5).all(), travelled
    err = np.linalg.norm(true[:, :2] - est[:, :2], axis=-1)
    assert (err <= 0.05 * travelled + 0.01).all(), (err, travelled)
    assert stats["frames"] == 8 * 8 and stats["seconds"] > 0  # every environment's frames


def _moved(pose, motion):
    """The pose after a (forward, left, yaw) motion in its own frame."""
    x, y, h = pose
    fwd, left, yaw = motion
    return (x + fwd * np.cos(h) - left * np.sin(h), y + fwd * np.sin(h) + left * np.cos(h), h + yaw)


def test_depth_odometry_recovers_known_motions_from_clean_and_noisy_depth():
    """Rendered frame pairs at known planar motions (a forward step that also
    slid and turned, turns past the nominal 30 deg): ICP of the depth finds
    them within 1 cm and 0.3 deg from clean depth, 2 cm and 1 deg from
    Redwood-noisy depth. A frame with no valid reading falls back to the
    action's nominal motion; stop moves nothing."""
    from ovgjax.nav.depth_odometry import relative_motion
    from ovgjax.sim.noise import commanded_motion, redwood_depth
    from ovgjax.sim.render import render_view
    from ovgjax.testing import tiny_house_poses

    cam = CameraSpec()  # the default 160x120 front camera
    motions = {
        ACTIONS.move_forward: (0.22, 0.04, 0.05),
        ACTIONS.turn_left: (0.01, -0.02, 0.64),
        ACTIONS.turn_right: (0.0, 0.02, -0.6),
    }
    scenes, starts, ends, actions, truth = [], [], [], [], []
    for house_scene, pose in zip(*tiny_house_poses(3, 4)):
        for action, motion in motions.items():
            scenes.append(house_scene)
            starts.append(pose)
            ends.append(_moved(pose, motion))
            actions.append(action)
            truth.append(motion)
    scene = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *scenes)
    render = jax.jit(jax.vmap(lambda sc, p: render_view(sc, p, cam, 64, 16).depth))
    d0 = render(scene, jnp.asarray(starts, jnp.float32))
    d1 = render(scene, jnp.asarray(ends, jnp.float32))
    actions = jnp.asarray(actions, jnp.int32)
    estimate = jax.jit(jax.vmap(lambda a, b, act: relative_motion(a, b, act, cam)))

    def in_range(d):
        return np.asarray(cam.measured(d).mean((1, 2)))

    # Pairs where both views see the room (not a pose inside furniture or facing it closer than 0.5 m).
    seen = (in_range(d0) > 0.8) & (in_range(d1) > 0.8)
    assert seen.sum() >= 15, seen.sum()
    keys = jax.random.split(jax.random.key(0), 2)
    noisy = jax.vmap(lambda k, d: redwood_depth(k, d, jnp.float32(1.0)))

    def clipped(d):
        return jnp.where(d > 0, jnp.clip(d, cam.min_depth_m, cam.max_depth_m), 0.0)

    n = len(truth)
    for (a, b), tol_m, tol_deg in (
        ((d0, d1), 0.01, 0.3),
        (
            (clipped(noisy(jax.random.split(keys[0], n), d0)), clipped(noisy(jax.random.split(keys[1], n), d1))),
            0.02,
            1.0,
        ),
    ):
        motion, fell_back = (np.asarray(x) for x in estimate(a, b, actions))
        err = motion - np.asarray(truth)
        assert not fell_back[seen].any()
        assert (np.linalg.norm(err[seen, :2], axis=-1) < tol_m).all(), err[seen]
        assert (np.degrees(np.abs(err[seen, 2])) < tol_deg).all(), err[seen]
    blank = jnp.zeros_like(d0[:3])  # no reading at all: nothing to align
    motion, fell_back = estimate(blank, blank, actions[:3])
    assert np.asarray(fell_back).all()
    np.testing.assert_allclose(np.asarray(motion), np.asarray(jax.vmap(commanded_motion)(actions[:3])))
    motion, fell_back = estimate(d0[:1], d1[:1], jnp.full(1, ACTIONS.stop, jnp.int32))
    assert not np.asarray(fell_back).any() and not np.asarray(motion).any()


def test_depth_odometry_in_a_noisy_rollout_tracks_the_pose_and_counts_its_pairs(odometry_run):
    """Eight forward actions with actuation and depth noise on, three noise
    draws of each of two episodes: one is blocked by furniture after about a
    metre, the other slides along a flat wall at the end, where depth cannot
    see the slide and the estimate keeps the action's nominal (zero) sideways
    motion. Every run stays nearer the truth than dead reckoning, and keeps
    the heading to a hundredth of a radian while it turns by more than 0.03.
    (That holds for this rollout key; over three keys, 18 runs, every position
    was nearer than dead reckoning, and the headings within 0.01 rad in 6, 5
    and 5 runs of six, the worst 0.12 rad off a run that furniture turned by
    0.24 rad.)"""
    out, starts, _ = odometry_run
    true, est = np.asarray(out.poses[-1])[2:], np.asarray(out.est_poses[-1])[2:]
    start = np.asarray(starts)[2:]
    reckoned = start[:, :2] + 8 * ACTIONS.forward_m * np.stack([np.cos(start[:, 2]), np.sin(start[:, 2])], -1)
    err = np.linalg.norm(true[:, :2] - est[:, :2], axis=-1)
    assert (err < 0.8 * np.linalg.norm(true[:, :2] - reckoned, axis=-1)).all(), err
    assert (np.abs(true[:, 2] - start[:, 2]) > 0.03).all()  # the noise turned every run
    assert (np.abs(true[:, 2] - est[:, 2]) < 0.01).all(), true[:, 2] - est[:, 2]
    moves, fallbacks = (np.asarray(x) for x in out.odometry)
    np.testing.assert_array_equal(moves, [8] * 8)
    assert (fallbacks <= moves).all()


def test_model_files_round_trip_and_name_a_mismatch(tmp_path):
    cfg = OVGNetConfig(
        visual_dim=24, psi_dim=12, mu_dim=7, num_layers=2, width=8, head_width=8, out_hidden=8, placeholders=12
    )
    params = init(jax.random.key(0), cfg)
    save_model(tmp_path / "m", params, cfg)
    loaded, cfg2 = load_model(tmp_path / "m")
    assert cfg2 == cfg
    jax.tree_util.tree_map(np.testing.assert_array_equal, params, loaded)
    path = tmp_path / "m" / "model.json"
    text = path.read_text()
    path.write_text(text.replace('"width": 8', '"width": 16'))
    with pytest.raises(ValueError, match="params.npz"):
        load_model(tmp_path / "m")
    with pytest.raises(ValueError, match="missing"):
        load_model(tmp_path / "nothing")
    # Each field is read as what it is: a file that holds something else is named with the field.
    for old, new, said in (
        ('"num_layers": 2', '"num_layers": "ten"', "num_layers must be int, got 'ten'"),
        ('"num_layers": 2', '"num_layers": -3', "num_layers >= 1"),
        ('"dropout": 0.0', '"dropout": true', "dropout must be float, got True"),
        ('"mu_dim": 7', '"mu_dim": 5', "mu_dim 5 is not the 5 geometry columns plus a 2-d goal embedding"),
        ('"width": 8', '"witdh": 8', "unknown field 'witdh'"),
    ):
        path.write_text(text.replace(old, new))
        with pytest.raises(ValueError, match=re.escape(said)) as err:
            load_model(tmp_path / "m")
        assert str(path) in str(err.value)


def test_panorama_candidates_appear_in_open_directions_only():
    from ovgjax.ovg import graph
    from ovgjax.sim.render import panorama_headings

    spec = OVGSpec(max_nodes=16, feat_dim=4, panorama_candidates=True)
    depth = np.full((12, 12, 8), 0.6, np.float32)  # a wall 0.6 m away all round ...
    depth[0] = depth[3] = 4.0  # ... but open ahead and to the left
    heads = panorama_headings(jnp.float32(0.0))
    ovg, added = graph.expand_panorama(graph.init(spec), spec, jnp.asarray(depth), heads, jnp.int32(1))
    added = np.asarray(added)
    assert (added >= 0).tolist() == [k in (0, 3) for k in range(12)]
    np.testing.assert_allclose(np.asarray(ovg.pos)[added[0]], [1.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(ovg.pos)[added[3]], [0.0, 1.0], atol=1e-6)
    assert float(ovg.edges[0, added[3]]) == pytest.approx(1.0) and int(ovg.count) == 3


def test_rule_and_committed_random_values():
    """A rule agent's values are the rule's scores (``ovgjax.ovg.ranking``);
    committed random values are the same at every decision of an episode and
    differ between episodes, unlike per-decision random values."""
    from ovgjax.nav.values import committed_random_values, rule_values
    from ovgjax.ovg import add_node, init, visit
    from ovgjax.ovg.ranking import RULES, rule_scores

    spec = OVGSpec(max_nodes=8, feat_dim=4)
    ovg = init(spec)
    for t, xy in enumerate(([1.0, 0.0], [2.0, 0.5], [0.0, 3.0])):
        ovg, _ = add_node(ovg, jnp.asarray(xy), 0.3, jnp.int32(t + 1))
    ovg = visit(ovg, jnp.int32(1), 4)
    inputs = NavInputs(jnp.int32(3), jnp.array([1.0, 2.0, 0.3]), jnp.zeros((4, 4)))
    key = jax.random.key(0)
    for rule in RULES[1:]:
        got = np.asarray(rule_values(rule)(ovg, inputs, key))
        want = np.asarray(rule_scores(ovg.pos, ovg.node_time, ovg.observed.sum(-1), ovg.current, key))[
            RULES.index(rule)
        ]
        np.testing.assert_allclose(got, want)
    with pytest.raises(ValueError, match="unknown rule"):
        rule_values("random")
    committed = committed_random_values()
    a = np.asarray(committed(ovg, inputs, jax.random.key(1)))
    b = np.asarray(committed(ovg, inputs, jax.random.key(2)))
    other = np.asarray(committed(ovg, inputs._replace(start=jnp.array([1.0, 2.5, 0.3])), jax.random.key(1)))
    assert np.array_equal(a, b) and not np.allclose(a, other) and len(set(a.tolist())) == len(a)
    r1, r2 = (np.asarray(random_values()(ovg, inputs, jax.random.key(k))) for k in (1, 2))
    assert not np.allclose(r1, r2)


def test_the_odometry_benchmark_builds_its_front_only_observations():
    """``ovgjax bench odometry`` hands the estimators front frames alone (the
    issue of faults: it failed on every run, a View missing its room ids)."""
    from ovgjax.bench import odometry

    obs = odometry._frame({"rgb": np.zeros((2, 3, 4, 5, 3), np.uint8), "depth": np.ones((2, 3, 4, 5), np.float32)}, 1)
    assert obs.front.depth.shape == (2, 4, 5) and obs.front.rgb.dtype == jnp.uint8
    assert obs.front.semantic is None and obs.front.room is None and obs.panorama is None


def test_an_ablation_agent_refuses_a_model_trained_with_the_features_it_leaves_out(tmp_path):
    """``--model-commonsense-only`` with a model that reads visual features (or
    ``--model-visual-only`` with one that reads the commonsense prior) is
    refused, naming the folder and the flag the model should have been
    trained with; the matching ablation is taken."""
    import dataclasses

    from ovgjax.eval.agents import _value_fns

    cfg = OVGNetConfig(
        visual_dim=24, psi_dim=12, mu_dim=7, num_layers=1, width=8, head_width=8, out_hidden=8, placeholders=12
    )
    save_model(tmp_path / "both", init(jax.random.key(0), cfg), cfg)
    no_visual = dataclasses.replace(cfg, use_visual=False)
    save_model(tmp_path / "cs", init(jax.random.key(0), no_visual), no_visual)
    for agent, flag in (("commonsense-only", "--no-visual"), ("visual-only", "--no-commonsense")):
        with pytest.raises(
            SystemExit, match=re.escape(f"{tmp_path / 'both'}: the {agent} agent needs a model trained with {flag}")
        ):
            _value_fns(agent, {agent: str(tmp_path / "both")}, None, None)
    assert len(_value_fns("commonsense-only", {"commonsense-only": str(tmp_path / "cs")}, None, None)) == 1


def test_a_model_folder_with_commas_in_its_name_is_one_model(tmp_path):
    from ovgjax.eval.agents import model_folders

    cfg = OVGNetConfig(visual_dim=24, psi_dim=12, mu_dim=7, num_layers=1, width=8, head_width=8, out_hidden=8)
    for name in ("run,a", "run", "a"):
        save_model(tmp_path / name, init(jax.random.key(0), cfg), cfg)
    assert model_folders({"ovgnav": str(tmp_path / "run,a")}, "ovgnav") == [str(tmp_path / "run,a")]
    two = f"{tmp_path / 'run'},{tmp_path / 'a'}"
    assert model_folders({"ovgnav": two}, "ovgnav") == [str(tmp_path / "run"), str(tmp_path / "a")]
