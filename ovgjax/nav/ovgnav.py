"""The OVG-Nav agent: global planning on the OVG, local FMM hops, last mile.

One pure ``act(state, obs, key)`` per step, vmapped by the rollout; every
branch is computed and selected, so the whole loop stays one program.

* **Global** (on reaching the subgoal, or on giving a hop up): update the OVG
  at the estimated position (``ovgjax.nav.grow.arrive``), ask the value
  function for v̂ of every node, pick the candidate with the highest v̂ among
  those the graph reaches, run Dijkstra on the OVG to it and take the first
  node of the path as the next subgoal. No candidate in sight: turn and
  look again (the front view expands candidates); after a full turn with
  none, head back to a random other visited node and look from there
  (``stop`` only when there is none: the agent is boxed in).
* **Local**: a navigation map anchored where the hop began, built from
  scratch for each hop by fusing front depth every step; FMM to the
  subgoal; after ``hop_max_steps`` (or ``stuck_max_steps`` without a path)
  the hop is given up and its subgoal and target are marked unreachable.
* **Last mile**: when the detector sees the goal, the goal point (median
  mask depth) becomes the target on a fresh map; ``stop`` within
  ``goal_reach_m`` of it. A last mile that finds no path is abandoned (the
  detection is ignored for a while) and exploration resumes.

The pose in ``obs.pose`` is whatever the rollout gives the agent: ground
truth in the clean setting, visual odometry in the noisy one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from ovgjax import geometry
from ovgjax.config import ACTIONS, PANORAMA
from ovgjax.geometry import rotate
from ovgjax.kernels import dijkstra, first_hop
from ovgjax.nav.grow import arrive, select
from ovgjax.nav.local import NavSpec, plan_step, point_ahead
from ovgjax.nav.values import ValueFn
from ovgjax.ovg import graph, ranking
from ovgjax.ovg.local_map import LocalMap, LocalMapSpec, empty, fuse, observe
from ovgjax.perception.detector import Detection, DetectorSpec, Sightings, confirm, detect_goal, forget, no_sightings
from ovgjax.perception.features import object_value_labels
from ovgjax.rollout.base import Policy
from ovgjax.sim.render import CameraSpec, panorama_view_spec

SUPPRESS_STEPS = 30  # steps a failed last mile's detections are ignored


def give_up_hop(blocked: jax.Array, subgoal: jax.Array, target: jax.Array, failed: jax.Array) -> jax.Array:
    """bool[N] nodes given up on, after a hop that ``failed``: its subgoal and
    the target it led to. With the subgoal alone, the next decision's
    Dijkstra may route to the same target through the same node (a visited
    node stays routable), and an agent whose values do not change between
    decisions (a learned model, the bounds) could try the same failing hop
    again. (The committed agents' stalls had another cause: an arrival
    merged into a nearer node than the reached one; docs/design.md.)"""
    ids = jnp.arange(blocked.shape[0])
    return blocked | (failed & ((ids == subgoal) | (ids == target)))


class NavInputs(NamedTuple):
    """Per episode: goal int32[] category; start float32[3] world pose of the
    start frame (the estimated pose begins there); field float32[H, W] the
    goal's geodesic field, read only by the oracle value function."""

    goal: jax.Array
    start: jax.Array
    field: jax.Array


class NavRecord(NamedTuple):
    """What the reports read and no decision does (the evaluation's online
    table and failure causes).

    Attributes:
      online: float32[1 + R, F] sums over the scored decisions (module doc)
        of the value function's and each rule's (``ovgjax.ovg.ranking.RULES``)
        fields ``ONLINE_FIELDS``: NRS, MDT, decisions, ESA correct and pairs,
        and the reference-definition ESA, graphs with an edge and MDT.
      online_targets: the same sums over the decisions that chose a new
        target (the first decision and every change of target): a committed
        agent's target scored once, not again at every hop towards it.
      changes: int32[] decisions that chose another target than the one before.
      sightings: int32[] last miles begun.
      lm_failures: int32[] last miles given up.
      boxed: bool[] stopped with no candidate and no node to go back to.
      goal_false: bool[] the detection that last set ``goal_xy`` was a false
        positive.
      stretch_xy: float32[2] where the agent stood when it last moved
        ``PROGRESS_M``.
      still: int32[] steps since then.
    """

    online: jax.Array
    online_targets: jax.Array
    changes: jax.Array
    sightings: jax.Array
    lm_failures: jax.Array
    boxed: jax.Array
    goal_false: jax.Array
    stretch_xy: jax.Array
    still: jax.Array


class NavState(NamedTuple):
    """The agent's memory: what its decisions read, and the record beside it.

    Attributes:
      inputs: NavInputs.
      ovg: the OVG.
      blocked: bool[N] nodes given up on.
      values: float32[N] v̂ at the last decision.
      target: int32[] the chosen candidate.
      subgoal: int32[] the node of the current hop.
      hop_steps: int32[] steps of the current hop.
      stuck: int32[] steps without a path.
      nav_map: LocalMap of the hop or the last mile.
      anchor: float32[2] its origin (start frame).
      last_mile: bool[] heading for a detected goal.
      goal_xy: float32[2] the goal point (start frame).
      lm_steps: int32[] steps of the last mile.
      suppress: int32[] steps left of ignoring detections.
      redecide: bool[] a decision is due without a failed hop.
      arrived: bool[] the last plan found the agent at its target.
      spins: int32[] turns made looking for a candidate.
      decisions: int32[] global decisions made.
      t: int32[] steps taken.
      detections: the places the detector reported (the consistency rule,
        ``DetectorSpec.confirmations``).
      record: NavRecord, read by the reports only.
    """

    inputs: NavInputs
    ovg: graph.OVG
    blocked: jax.Array
    values: jax.Array
    target: jax.Array
    subgoal: jax.Array
    hop_steps: jax.Array
    stuck: jax.Array
    nav_map: LocalMap
    anchor: jax.Array
    last_mile: jax.Array
    goal_xy: jax.Array
    lm_steps: jax.Array
    suppress: jax.Array
    redecide: jax.Array
    arrived: jax.Array
    spins: jax.Array
    decisions: jax.Array
    t: jax.Array
    detections: Sightings
    record: NavRecord


PROGRESS_M = 0.5  # NavState.still counts the steps since the agent last moved this far

ONLINE_FIELDS = ("nrs", "mdt_m", "decisions", "esa_correct", "esa_pairs", "esa_ref", "edge_graphs", "mdt_ref_m")


def online_scores(
    ovg: graph.OVG,
    values: jax.Array,
    cand: jax.Array,
    target: jax.Array,
    inputs,
    label_grid: tuple[tuple[float, float], float],
    key: jax.Array,
) -> jax.Array:
    """float32[1 + R, F]: one decision's ranking (``ONLINE_FIELDS``) of the
    value function's ``values`` and of every feature-free rule, against the
    oracle's values of the candidates ``cand`` it chose between; all 0 when
    the chosen ``target`` has no label (no navigable cell near it)."""
    origin_xy, cell_size_m = label_grid
    v, known = object_value_labels(ovg, inputs.field, origin_xy, cell_size_m, inputs.start)
    rules = ranking.rule_scores(ovg.pos, ovg.node_time, ovg.observed.sum(-1), ovg.current, key)
    scores = jnp.concatenate([values[None], rules])
    scored = cand & known
    m = jax.vmap(lambda sc: ranking.ranking(sc, v, scored, known, ovg.edges, ovg.pos))(scores)
    ok = known[target] & cand[target]
    edged = (m.edge_pairs > 0).astype(jnp.float32)
    rows = jnp.stack(
        [
            m.nrs,
            m.mdt_m,
            m.has_candidate.astype(jnp.float32),
            m.esa_correct,
            m.esa_pairs,
            m.esa_ref * edged,
            edged,
            m.mdt_ref_m,
        ],
        -1,
    )
    return jnp.where(ok, rows, 0.0)


def detect_panorama(
    pano, goal: jax.Array, pano_camera: CameraSpec, key: jax.Array, spec: DetectorSpec, front_pixels: int
) -> Detection:
    """The goal in the 12 panorama views: the view with the largest mask, its
    point turned into the agent frame (view k looks 30 deg * k to the left).

    The panorama is one frame for the detector, so its per-frame rates apply
    once per panorama: one key serves every view (one miss draw, one
    false-positive draw), a true detection in any view wins over a false one,
    and a false one is reported only when no view reports the goal. (Twelve
    independent draws made the false-positive rate of a panorama
    1 - (1 - rate)^12, 21.5% at 0.02.) The minimum mask area is the front
    detector's share (of ``front_pixels``) of a view's image.
    """
    min_px = max(3, round(spec.min_area_px / front_pixels * pano_camera.width * pano_camera.height))
    kw = {**spec.frame_kw(), "min_area_px": min_px}
    dets = jax.vmap(lambda v: detect_goal(v, goal, pano_camera, key, **kw))(pano)
    true = dets.found & ~dets.false_positive
    best = jnp.argmax(jnp.where(true, dets.area, jnp.where(dets.found & ~true.any(), dets.area, -1)))
    ang = jnp.radians(PANORAMA.view_deg) * best
    return Detection(dets.found[best], rotate(dets.point[best], ang), dets.area[best], dets.false_positive[best])


class Due(NamedTuple):
    """Where the hop stands before a step's decision (``Policy.prepare``):
    due bool[] a global decision is due; reached bool[] the subgoal was reached."""

    due: jax.Array
    reached: jax.Array


class Decision(NamedTuple):
    """What a global decision computes (``Policy.decide``), used only where one
    is due: the grown OVG, its values float32[N], the target and the first
    hop int32[], any candidate / any visited node to go back to bool[], the
    decision's online scores, and the goal as the panorama's detector saw it."""

    ovg: graph.OVG
    values: jax.Array
    target: jax.Array
    hop: jax.Array
    any_cand: jax.Array
    any_back: jax.Array
    online: jax.Array
    pano: Detection


@dataclass(frozen=True)
class OVGNavSpec:
    """The settings and parts of one OVG-Nav agent (static under ``jit``).

    Attributes:
      camera: the front camera.
      encoder: the OVG's visual encoder (``ovgjax.perception.encoders``).
      value_fn: the value function (``ovgjax.nav.values``).
      ovg: the OVG's shape.
      nav: local and last-mile settings.
      map: the expansion's local map.
      detector: the goal detector's settings.
      pano_camera: one panorama view's camera.
      label_grid: (origin_xy, cell_size_m) of ``NavInputs.field``: with it,
        every decision is scored against the oracle's values ("online NRS",
        ``NavRecord.online``); without, ``online`` stays 0.
    """

    camera: CameraSpec
    encoder: Callable
    value_fn: ValueFn
    ovg: graph.OVGSpec
    nav: NavSpec = NavSpec()
    map: LocalMapSpec = LocalMapSpec()
    detector: DetectorSpec = DetectorSpec()
    pano_camera: CameraSpec = field(default_factory=panorama_view_spec)
    label_grid: tuple[tuple[float, float], float] | None = None


class LocalPlan(NamedTuple):
    """One step of local planning (``local_step``): the fused map, the plan
    towards the subgoal or the goal point, and the steps without a path."""

    nav_map: LocalMap
    plan: Any
    stuck: jax.Array


class LastMile(NamedTuple):
    """How the last mile stands after a step's plan (``last_mile``): arrived
    bool[] at the goal point; failed bool[] given up (no path in time)."""

    arrived: jax.Array
    failed: jax.Array


def init_state(spec: OVGNavSpec, inputs: NavInputs) -> NavState:
    """The memory of an episode's first step."""
    n, i0, no = spec.ovg.max_nodes, jnp.int32(0), jnp.bool_(False)
    record = NavRecord(
        online=jnp.zeros((1 + len(ranking.RULES), len(ONLINE_FIELDS)), jnp.float32),
        online_targets=jnp.zeros((1 + len(ranking.RULES), len(ONLINE_FIELDS)), jnp.float32),
        changes=i0,
        sightings=i0,
        lm_failures=i0,
        boxed=no,
        goal_false=no,
        stretch_xy=jnp.zeros(2, jnp.float32),
        still=i0,
    )
    return NavState(
        inputs=inputs,
        ovg=graph.init(spec.ovg),
        blocked=jnp.zeros(n, bool),
        values=jnp.zeros(n, jnp.float32),
        target=i0,
        subgoal=i0,
        hop_steps=i0,
        stuck=i0,
        nav_map=empty(spec.nav.map),
        anchor=jnp.zeros(2, jnp.float32),
        last_mile=no,
        goal_xy=jnp.zeros(2, jnp.float32),
        lm_steps=i0,
        suppress=i0,
        redecide=no,
        arrived=no,
        spins=i0,
        decisions=i0,
        t=i0,
        detections=no_sightings(),
        record=record,
    )


def at_subgoal(spec: OVGNavSpec, s: NavState, xy: jax.Array) -> jax.Array:
    """Whether the agent stands at its subgoal (the local plan found it
    there, or it is within ``reach_m``)."""
    return (s.t > 0) & (s.arrived | (jnp.linalg.norm(xy - s.ovg.pos[s.subgoal]) <= spec.nav.reach_m))


def decide(spec: OVGNavSpec, s: NavState, obs, xy: jax.Array, heading: jax.Array, key: jax.Array) -> Decision:
    """The global decision: the grown OVG, its values, target and first hop,
    any candidate / visited node to go back to, the online scores (the
    panorama's detection is ``decide_step``'s)."""
    n = spec.ovg.max_nodes
    k_enc, k_val = jax.random.split(key)
    at = jnp.where(at_subgoal(spec, s, xy), s.subgoal, -1)
    ovg = arrive(s.ovg, spec.ovg, spec.map, spec.camera, spec.encoder, obs, xy, heading, k_enc, s.t, s.t > 0, at)
    values = spec.value_fn(ovg, s.inputs, k_val)
    dist, pred = dijkstra(jnp.where(ovg.edges > 0, ovg.edges, jnp.inf), ovg.valid, ovg.current)
    cand = ovg.valid & ~ovg.visited & ~s.blocked & jnp.isfinite(dist)
    target = jnp.argmax(jnp.where(cand, values, -jnp.inf)).astype(jnp.int32)
    # With no candidate in sight even after a full turn: go back to a
    # random other visited node and look again from there.
    back = ovg.valid & ovg.visited & (jnp.arange(n) != ovg.current) & jnp.isfinite(dist)
    k_back = jax.random.fold_in(k_val, 1)
    revisit = jnp.argmax(jnp.where(back, jax.random.uniform(k_back, (n,)), -1.0)).astype(jnp.int32)
    online = jnp.zeros_like(s.record.online)
    if spec.label_grid is not None:  # static
        online = online_scores(ovg, values, cand, target, s.inputs, spec.label_grid, jax.random.fold_in(k_val, 2))
    target = jnp.where(jnp.any(cand), target, revisit)
    hop = jnp.maximum(first_hop(pred, target), 0).astype(jnp.int32)
    return Decision(ovg, values, target, hop, jnp.any(cand), jnp.any(back), online, pano=None)


def hop_status(spec: OVGNavSpec, s: NavState, xy: jax.Array) -> tuple[NavState, Due]:
    """Stage 1, where the hop stands: s with a given-up subgoal blocked, and
    whether a global decision is due and the subgoal was reached."""
    nav = spec.nav
    reached = at_subgoal(spec, s, xy)
    give_up = ~reached & ((s.hop_steps >= nav.hop_max_steps) | (s.stuck >= nav.stuck_max_steps))
    due = (s.t == 0) | s.redecide | (~s.last_mile & (reached | give_up))
    failed = due & give_up & (s.t > 0) & ~s.redecide & ~s.last_mile
    return s._replace(blocked=give_up_hop(s.blocked, s.subgoal, s.target, failed)), Due(due, reached)


def global_step(
    spec: OVGNavSpec, s: NavState, xy: jax.Array, due: Due, d: Decision
) -> tuple[NavState, jax.Array, jax.Array]:
    """Stage 2, the global decision where one is due: (s with the grown
    OVG, its values, target and first hop; look: turn to look around;
    boxed_in: no candidate and no visited node to go back to)."""
    changed = d.any_cand & (s.decisions > 0) & (d.target != s.target)
    exhausted = due.due & ~d.any_cand
    # A fresh arrival (not a turn of looking around) may look around again.
    spins = jnp.where(due.due & due.reached & ~s.redecide, 0, s.spins)
    look = exhausted & (spins < ACTIONS.turns_per_circle)
    # After a full turn, decide() has already aimed at another visited node;
    # with none to go back to, the agent is boxed in.
    boxed_in = exhausted & ~look & ~d.any_back
    new_target = changed | (d.any_cand & (s.decisions == 0))
    record = s.record._replace(
        online=s.record.online + d.online,
        online_targets=s.record.online_targets + jnp.where(new_target, d.online, 0.0),
        changes=s.record.changes + changed.astype(jnp.int32),
    )
    # The grown OVG where due, the current one elsewhere (``keep``, ``act``).
    s = select(
        due.due,
        s._replace(
            values=d.values,
            target=d.target,
            subgoal=d.hop,
            hop_steps=jnp.int32(0),
            stuck=jnp.int32(0),
            nav_map=empty(spec.nav.map),
            anchor=xy,
            redecide=jnp.bool_(False),
            arrived=jnp.bool_(False),
            decisions=s.decisions + 1,
            record=record,
        ),
        s,
    )._replace(ovg=d.ovg)
    s = s._replace(spins=jnp.where(look, spins + 1, jnp.where(due.due & d.any_cand, 0, spins)))
    return s, look, boxed_in


def goal_detection(
    spec: OVGNavSpec, s: NavState, obs, xy: jax.Array, heading: jax.Array, due: Due, pano: Detection, key: jax.Array
) -> NavState:
    """Stage 3, the last mile's goal point from the detector (front view
    every step; the panorama's detection too where the agent has just
    decided), once its place is confirmed (``DetectorSpec.confirmations``),
    on a fresh map the first time."""
    det = detect_goal(obs.front, s.inputs.goal, spec.camera, key, **spec.detector.frame_kw())
    det = select(due.due & ~det.found & pano.found, pano, det)
    point = point_ahead(xy, heading, det.point)
    places, seen = confirm(s.detections, det.found & (s.suppress == 0), point, spec.detector)
    enter = seen & ~s.last_mile
    fresh = s._replace(nav_map=empty(spec.nav.map), anchor=xy, stuck=jnp.int32(0), lm_steps=jnp.int32(0))
    s = select(enter, fresh, s)
    record = s.record._replace(
        sightings=s.record.sightings + enter.astype(jnp.int32),
        goal_false=jnp.where(seen, det.false_positive, s.record.goal_false),
    )
    return s._replace(
        detections=places,
        last_mile=s.last_mile | seen,
        goal_xy=jnp.where(seen, point, s.goal_xy),
        record=record,
    )


def local_step(spec: OVGNavSpec, s: NavState, obs, xy: jax.Array, heading: jax.Array) -> LocalPlan:
    """Stage 4, local planning: the front depth fused into the hop's map,
    and FMM towards the subgoal, or the goal point on the last mile."""
    nav = spec.nav
    pose_map = jnp.concatenate([xy - s.anchor, heading[None]])
    nav_map = fuse(s.nav_map, observe(obs.front.depth, spec.camera, nav.map, pose_map))
    target_xy = jnp.where(s.last_mile, s.goal_xy, s.ovg.pos[s.subgoal]) - s.anchor
    radius = jnp.where(s.last_mile, nav.goal_reach_m, nav.reach_m)
    plan = plan_step(nav_map, nav, pose_map, target_xy, radius)
    stuck = jnp.where(plan.reachable | plan.at_target, 0, s.stuck + 1)
    return LocalPlan(nav_map, plan, stuck)


def last_mile(spec: OVGNavSpec, s: NavState, local: LocalPlan) -> LastMile:
    """Stage 5, the last mile: arrived at the goal point, or given up after
    ``last_mile_max_steps`` (or ``stuck_max_steps`` without a path)."""
    nav = spec.nav
    at = local.plan.at_target
    over = (s.lm_steps >= nav.last_mile_max_steps) | (local.stuck >= nav.stuck_max_steps)
    return LastMile(arrived=s.last_mile & at, failed=s.last_mile & ~at & over)


def take_action(
    spec: OVGNavSpec, s: NavState, local: LocalPlan, lm: LastMile, look: jax.Array, boxed_in: jax.Array
) -> tuple[NavState, jax.Array]:
    """The step's action and the state after it: stop at the goal or when
    boxed in, turn to look around, else the local plan's action."""
    stop = lm.arrived | boxed_in
    action = jnp.where(stop, ACTIONS.stop, jnp.where(look & ~s.last_mile, ACTIONS.turn_left, local.plan.action))
    failed = lm.failed
    record = s.record._replace(
        lm_failures=s.record.lm_failures + failed.astype(jnp.int32), boxed=s.record.boxed | boxed_in
    )
    new = s._replace(
        nav_map=local.nav_map,
        stuck=jnp.where(failed, 0, local.stuck),
        hop_steps=s.hop_steps + 1,
        last_mile=s.last_mile & ~failed,
        lm_steps=jnp.where(s.last_mile, s.lm_steps + 1, 0),
        suppress=jnp.where(failed, SUPPRESS_STEPS, jnp.maximum(s.suppress - 1, 0)),
        redecide=failed | (look & ~s.last_mile),
        arrived=local.plan.at_target & ~s.last_mile,
        t=s.t + 1,
        detections=forget(s.detections, s.goal_xy, spec.detector, failed),
        record=record,
    )
    return new, action.astype(jnp.int32)


# A step is prepare -> decide -> finish. ``act`` runs the three on every
# environment; the rollout may instead run ``decide`` (the panorama's
# uses, the OVG update, the encoder and the values) only on the
# environments whose decision is due (``make_rollout``'s ``decide_share``).
def step_keys(key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(decision, front detector, panorama detector) keys of one step."""
    k_dec, k_det = jax.random.split(key)
    k_front, k_pano = jax.random.split(k_det)
    return k_dec, k_front, k_pano


def prepare(spec: OVGNavSpec, s: NavState, obs) -> tuple[NavState, Due]:
    """Progress bookkeeping, then stage 1 (where the hop stands)."""
    xy, _ = geometry.world_to_start_frame(obs.pose, s.inputs.start)
    moved = jnp.linalg.norm(xy - s.record.stretch_xy) >= PROGRESS_M
    record = s.record._replace(
        stretch_xy=jnp.where(moved, xy, s.record.stretch_xy), still=jnp.where(moved, 0, s.record.still + 1)
    )
    return hop_status(spec, s._replace(record=record), xy)


def decide_step(spec: OVGNavSpec, s: NavState, obs, key: jax.Array) -> Decision:
    """The global decision at this step (its result is used only where due),
    with the goal as the panorama's detector sees it."""
    k_dec, _, k_pano = step_keys(key)
    xy, heading = geometry.world_to_start_frame(obs.pose, s.inputs.start)
    front_px = spec.camera.width * spec.camera.height
    pano = detect_panorama(obs.panorama, s.inputs.goal, spec.pano_camera, k_pano, spec.detector, front_px)
    return decide(spec, s, obs, xy, heading, k_dec)._replace(pano=pano)


def finish(spec: OVGNavSpec, s: NavState, obs, key: jax.Array, due: Due, d: Decision) -> tuple[NavState, jax.Array]:
    """Stages 2-5 given the decision; reads only the front view and the pose."""
    _, k_front, _ = step_keys(key)
    xy, heading = geometry.world_to_start_frame(obs.pose, s.inputs.start)
    s, look, boxed_in = global_step(spec, s, xy, due, d)
    s = goal_detection(spec, s, obs, xy, heading, due, d.pano, k_front)
    local = local_step(spec, s, obs, xy, heading)
    return take_action(spec, s, local, last_mile(spec, s, local), look, boxed_in)


def keep(s: NavState) -> Decision:
    """The decision of a step without one: the OVG as it is, zeros elsewhere
    (``finish`` takes the decision's OVG as the state's, due or not)."""
    i0, no = jnp.int32(0), jnp.bool_(False)
    none = Detection(no, jnp.zeros(2, jnp.float32), i0, no)
    return Decision(s.ovg, jnp.zeros_like(s.values), i0, i0, no, no, jnp.zeros_like(s.record.online), none)


def act(spec: OVGNavSpec, s: NavState, obs, key: jax.Array) -> tuple[NavState, jax.Array]:
    """One step on every environment: prepare, decide, finish."""
    s, due = prepare(spec, s, obs)
    d = decide_step(spec, s, obs, key)
    return finish(spec, s, obs, key, due, d._replace(ovg=select(due.due, d.ovg, s.ovg)))


def ovgnav_policy(spec: OVGNavSpec) -> Policy:
    """The agent of ``spec`` as a rollout ``Policy``."""
    return Policy(
        init=lambda inputs, key: init_state(spec, inputs),
        act=partial(act, spec),
        prepare=partial(prepare, spec),
        decide=partial(decide_step, spec),
        finish=partial(finish, spec),
        keep=keep,
    )


def make_ovgnav_policy(
    camera: CameraSpec,
    encoder,
    value_fn: ValueFn,
    ovg_spec: graph.OVGSpec,
    nav: NavSpec = NavSpec(),
    map_spec: LocalMapSpec = LocalMapSpec(),
    detector: DetectorSpec = DetectorSpec(),
    pano_camera: CameraSpec | None = None,
    label_grid: tuple[tuple[float, float], float] | None = None,
) -> Policy:
    """OVG-Nav with a pluggable value function (``ovgjax.nav.values``): the
    policy of ``OVGNavSpec(...)`` with these fields (``pano_camera`` defaults
    to ``panorama_view_spec()``)."""
    spec = OVGNavSpec(
        camera,
        encoder,
        value_fn,
        ovg_spec,
        nav=nav,
        map=map_spec,
        detector=detector,
        pano_camera=pano_camera or panorama_view_spec(),
        label_grid=label_grid,
    )
    return ovgnav_policy(spec)
