"""OVG-Nav's stages one by one (``ovgjax.nav.ovgnav``): hop status, the
global step, goal detection, the local step, the last mile and the action,
each on a state built by hand; the whole agent runs in ``test_nav``."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.config import ACTIONS
from ovgjax.nav import ovgnav
from ovgjax.nav.local import NavSpec
from ovgjax.nav.ovgnav import Decision, Due, LastMile, LocalPlan, NavInputs, OVGNavSpec
from ovgjax.nav.values import random_values
from ovgjax.ovg import OVGSpec
from ovgjax.ovg.local_map import LocalMapSpec
from ovgjax.perception import DetectorSpec
from ovgjax.perception.detector import Detection
from ovgjax.sim import CameraSpec
from ovgjax.sim.render import View

CAMERA = CameraSpec(width=16, height=12)
SPEC = OVGNavSpec(
    camera=CAMERA,
    encoder=None,  # only ``decide`` encodes, and no test here runs it
    value_fn=random_values(),
    ovg=OVGSpec(max_nodes=6, feat_dim=4),
    nav=NavSpec(map=LocalMapSpec(map_cells=32, cell_size_m=0.1), hop_max_steps=5, stuck_max_steps=3),
    detector=DetectorSpec(min_area_px=4),
)
GOAL = 2


def _state(**changes) -> ovgnav.NavState:
    """A state after some steps: nodes 0-3 in a row 1 m apart, the agent at
    node 0 heading for node 2 through node 1."""
    s = ovgnav.init_state(SPEC, NavInputs(jnp.int32(GOAL), jnp.zeros(3), jnp.zeros((4, 4))))
    pos = jnp.zeros((6, 2)).at[:4, 0].set(jnp.arange(4.0))
    s = s._replace(ovg=s.ovg._replace(pos=pos), subgoal=jnp.int32(1), target=jnp.int32(2), t=jnp.int32(4))
    return s._replace(**changes)


def _decision(s, any_cand=True, any_back=True, target=3, hop=2) -> Decision:
    none = Detection(jnp.bool_(False), jnp.zeros(2), jnp.int32(0), jnp.bool_(False))
    online = jnp.ones_like(s.record.online)
    values = jnp.arange(6.0)
    flag = jnp.bool_
    return Decision(s.ovg, values, jnp.int32(target), jnp.int32(hop), flag(any_cand), flag(any_back), online, none)


def test_hop_status_gives_up_a_long_hop_and_decides_at_arrival_and_at_the_start():
    far = jnp.array([0.0, 0.0])  # node 1 is 1 m away: not reached
    s, due = ovgnav.hop_status(SPEC, _state(hop_steps=jnp.int32(2)), far)
    assert not bool(due.due) and not bool(s.blocked.any())
    s, due = ovgnav.hop_status(SPEC, _state(hop_steps=jnp.int32(5)), far)  # hop_max_steps
    assert bool(due.due) and not bool(due.reached)
    np.testing.assert_array_equal(np.asarray(s.blocked), [False, True, True, False, False, False])
    s, due = ovgnav.hop_status(SPEC, _state(stuck=jnp.int32(3)), far)  # stuck_max_steps
    assert bool(due.due) and bool(s.blocked[1])
    s, due = ovgnav.hop_status(SPEC, _state(), jnp.array([0.9, 0.0]))  # within reach_m of node 1
    assert bool(due.due) and bool(due.reached) and not bool(s.blocked.any())
    s, due = ovgnav.hop_status(SPEC, _state(t=jnp.int32(0), hop_steps=jnp.int32(9)), far)
    assert bool(due.due) and not bool(s.blocked.any())  # the first step decides, nothing failed
    # On the last mile no hop is due, not even a long one.
    s, due = ovgnav.hop_status(SPEC, _state(last_mile=jnp.bool_(True), hop_steps=jnp.int32(9)), far)
    assert not bool(due.due) and not bool(s.blocked.any())


def test_global_step_takes_a_due_decision_and_turns_then_boxes_in_without_candidates():
    xy = jnp.array([0.2, 0.1])
    s0 = _state(decisions=jnp.int32(1))
    s, look, boxed = ovgnav.global_step(SPEC, s0, xy, Due(jnp.bool_(True), jnp.bool_(True)), _decision(s0))
    assert (int(s.target), int(s.subgoal), int(s.decisions), int(s.record.changes)) == (3, 2, 2, 1)
    np.testing.assert_array_equal(np.asarray(s.anchor), np.asarray(xy))
    assert float(s.record.online.sum()) == s0.record.online.size and not bool(look) and not bool(boxed)
    same = ovgnav.global_step(SPEC, s0, xy, Due(jnp.bool_(True), jnp.bool_(True)), _decision(s0, target=2))[0]
    assert int(same.decisions) == 2 and int(same.record.changes) == 0  # the same target again: no change
    # Not due: the decision is not taken (its graph is, see ``keep``).
    s, look, boxed = ovgnav.global_step(SPEC, s0, xy, Due(jnp.bool_(False), jnp.bool_(False)), _decision(s0))
    assert (int(s.target), int(s.subgoal), int(s.decisions), int(s.record.changes)) == (2, 1, 1, 0)
    assert float(s.record.online.sum()) == 0 and not bool(look)
    # No candidate: look around for a full turn, then boxed in where no node is left to go back to.
    due = Due(jnp.bool_(True), jnp.bool_(False))
    s, look, boxed = ovgnav.global_step(SPEC, s0, xy, due, _decision(s0, any_cand=False, any_back=False))
    assert bool(look) and not bool(boxed) and int(s.spins) == 1
    full = s0._replace(spins=jnp.int32(ACTIONS.turns_per_circle))
    s, look, boxed = ovgnav.global_step(SPEC, full, xy, due, _decision(full, any_cand=False, any_back=False))
    assert not bool(look) and bool(boxed)
    s, look, boxed = ovgnav.global_step(SPEC, full, xy, due, _decision(full, any_cand=False, any_back=True))
    assert not bool(look) and not bool(boxed)  # decide() aimed at a visited node to go back to


def _view(goal_px: int, depth_m: float) -> View:
    """A front view whose left ``goal_px`` columns show the goal at ``depth_m``."""
    h, w = CAMERA.height, CAMERA.width
    sem = jnp.full((h, w), -1, jnp.int32).at[:, :goal_px].set(GOAL)
    depth = jnp.full((h, w), 5.0).at[:, :goal_px].set(depth_m)
    ids = jnp.zeros((h, w), jnp.int32)
    return View(jnp.zeros((h, w, 3), jnp.uint8), depth, sem, ids, ids, ids)


class _Obs(NamedTuple):
    front: View


def test_goal_detection_enters_the_last_mile_at_the_goal_point_on_a_fresh_map():
    s0 = _state(anchor=jnp.array([5.0, 5.0]), stuck=jnp.int32(2))
    xy, heading, key = jnp.array([0.5, 0.0]), jnp.float32(0.0), jax.random.key(0)
    none = _decision(s0).pano
    no_due = Due(jnp.bool_(False), jnp.bool_(False))
    s = ovgnav.goal_detection(SPEC, s0, _Obs(_view(4, 2.0)), xy, heading, no_due, none, key)
    assert bool(s.last_mile) and int(s.record.sightings) == 1 and not bool(s.record.goal_false)
    assert float(s.goal_xy[0]) == 2.5 and float(s.goal_xy[1]) > 0  # 2 m ahead, on the left
    np.testing.assert_array_equal(np.asarray(s.anchor), np.asarray(xy))
    assert int(s.stuck) == 0
    # Out of range, or too few pixels: nothing changes.
    for view in (_view(4, 3.5), _view(0, 2.0)):
        s = ovgnav.goal_detection(SPEC, s0, _Obs(view), xy, heading, no_due, none, key)
        assert not bool(s.last_mile) and int(s.record.sightings) == 0
    # Suppressed after a failed last mile.
    quiet = s0._replace(suppress=jnp.int32(3))
    s = ovgnav.goal_detection(SPEC, quiet, _Obs(_view(4, 2.0)), xy, heading, no_due, none, key)
    assert not bool(s.last_mile)
    # The panorama's detection counts where the agent has just decided.
    seen = Detection(jnp.bool_(True), jnp.array([0.0, 1.5]), jnp.int32(9), jnp.bool_(False))
    due = Due(jnp.bool_(True), jnp.bool_(False))
    s = ovgnav.goal_detection(SPEC, s0, _Obs(_view(0, 2.0)), xy, heading, due, seen, key)
    assert bool(s.last_mile)
    np.testing.assert_allclose(np.asarray(s.goal_xy), [0.5, 1.5], atol=1e-6)


def test_local_step_heads_for_the_subgoal_or_on_the_last_mile_for_the_goal_point():
    step = jax.jit(lambda s, obs, xy, h: ovgnav.local_step(SPEC, s, obs, xy, h))
    open_view = _view(0, 2.0)._replace(depth=jnp.full((CAMERA.height, CAMERA.width), 2.5))
    s0 = _state(subgoal=jnp.int32(1))  # node 1 is 1 m ahead
    local = step(s0, _Obs(open_view), jnp.zeros(2), jnp.float32(0.0))
    assert int(local.plan.action) == ACTIONS.move_forward and bool(local.plan.reachable)
    assert bool(local.nav_map.free.any())  # the front depth is fused into the hop's map
    lm = s0._replace(last_mile=jnp.bool_(True), goal_xy=jnp.array([0.0, 1.0]))  # 1 m to the left
    local = step(lm, _Obs(open_view), jnp.zeros(2), jnp.float32(0.0))
    assert int(local.plan.action) == ACTIONS.turn_left
    at = step(lm, _Obs(open_view), jnp.array([0.0, 0.9]), jnp.float32(0.0))
    assert bool(at.plan.at_target) and int(at.stuck) == 0


class _Plan(NamedTuple):
    action: jax.Array
    at_target: jax.Array
    reachable: jax.Array


def _local(s, at_target=False, stuck=0) -> LocalPlan:
    plan = _Plan(jnp.int32(ACTIONS.move_forward), jnp.bool_(at_target), jnp.bool_(True))
    return LocalPlan(s.nav_map, plan, jnp.int32(stuck))


def test_the_last_mile_arrives_or_gives_up_and_the_action_stops_turns_or_follows_the_plan():
    s = _state(last_mile=jnp.bool_(True), lm_steps=jnp.int32(3))
    assert tuple(map(bool, ovgnav.last_mile(SPEC, s, _local(s, at_target=True)))) == (True, False)
    assert tuple(map(bool, ovgnav.last_mile(SPEC, s, _local(s)))) == (False, False)
    assert tuple(map(bool, ovgnav.last_mile(SPEC, s, _local(s, stuck=3)))) == (False, True)
    late = s._replace(lm_steps=jnp.int32(SPEC.nav.last_mile_max_steps))
    assert tuple(map(bool, ovgnav.last_mile(SPEC, late, _local(late)))) == (False, True)
    off = _state(lm_steps=jnp.int32(10**6))
    assert tuple(map(bool, ovgnav.last_mile(SPEC, off, _local(off, at_target=True, stuck=9)))) == (False, False)

    no, yes = jnp.bool_(False), jnp.bool_(True)
    new, action = ovgnav.take_action(SPEC, s, _local(s, at_target=True), LastMile(yes, no), no, no)
    assert int(action) == ACTIONS.stop and int(new.t) == int(s.t) + 1
    new, action = ovgnav.take_action(SPEC, s, _local(s, stuck=3), LastMile(no, yes), no, no)
    assert int(action) == ACTIONS.move_forward and not bool(new.last_mile)
    assert (int(new.suppress), int(new.stuck), int(new.record.lm_failures), bool(new.redecide)) == (
        ovgnav.SUPPRESS_STEPS,
        0,
        1,
        True,
    )
    off = _state()
    new, action = ovgnav.take_action(SPEC, off, _local(off), LastMile(no, no), yes, no)
    assert int(action) == ACTIONS.turn_left and bool(new.redecide)
    new, action = ovgnav.take_action(SPEC, off, _local(off), LastMile(no, no), no, yes)
    assert int(action) == ACTIONS.stop and bool(new.record.boxed)
