"""The shortest-path oracle: follows the goal's geodesic field, grows an OVG.

It drives data collection (OVGs along shortest paths, docs/design.md)
and serves as the upper bound in evaluation. Each step it takes the FMM
action rule's action on the oracle distance field at its true cell and stops
inside the success region. With ``build_ovg`` it also grows the OVG from its
observations: at the start and whenever it has moved ``node_every_m`` from the
current node, it adds (or merges into) a visited node there, fills the node's
placeholders from the encoded panorama, expands candidates from the front
depth's local map, and links the panoramic directions.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ovgjax import geometry
from ovgjax.config import ACTIONS
from ovgjax.kernels import fmm_action
from ovgjax.nav.grow import arrive, select
from ovgjax.ovg import graph
from ovgjax.ovg.local_map import LocalMapSpec
from ovgjax.rollout.base import Policy
from ovgjax.sim.render import CameraSpec


class OracleInputs(NamedTuple):
    """Per episode: field float32[H, W] (metres to the goal's success region,
    grid origin and cell size shared by the batch) and start float32[3]."""

    field: jax.Array
    start: jax.Array


class OracleState(NamedTuple):
    """inputs; ovg (an OVG, or None without ``build_ovg``); node_xy float32[2]
    world position of the last node; decisions int32[] OVG updates made
    (steps that arrived at a node); t int32[] step."""

    inputs: OracleInputs
    ovg: object
    node_xy: jax.Array
    decisions: jax.Array
    t: jax.Array


def make_oracle_policy(
    origin_xy: tuple[float, float],
    cell_size_m: float,
    camera: CameraSpec,
    encoder=None,
    ovg_spec: graph.OVGSpec | None = None,
    map_spec: LocalMapSpec = LocalMapSpec(),
    node_every_m: float = 1.0,
) -> Policy:
    """The oracle policy; it grows an OVG when ``encoder`` and ``ovg_spec`` are given."""
    build = encoder is not None and ovg_spec is not None

    def init(inputs: OracleInputs, key: jax.Array) -> OracleState:
        ovg = graph.init(ovg_spec) if build else None
        return OracleState(inputs=inputs, ovg=ovg, node_xy=inputs.start[:2], decisions=jnp.int32(0), t=jnp.int32(0))

    def grow(state: OracleState, obs, key) -> tuple[object, jax.Array, jax.Array]:
        xy, heading = geometry.world_to_start_frame(obs.pose, state.inputs.start)
        moved = jnp.linalg.norm(obs.pose[:2] - state.node_xy) >= node_every_m
        upd = arrive(state.ovg, ovg_spec, map_spec, camera, encoder, obs, xy, heading, key, state.t, moved)
        decide = moved | (state.t == 0)
        ovg = select(decide, upd, state.ovg)
        return ovg, jnp.where(moved, obs.pose[:2], state.node_xy), decide

    def act(state: OracleState, obs, key: jax.Array) -> tuple[OracleState, jax.Array]:
        cell = jnp.floor((obs.pose[:2][::-1] - jnp.asarray(origin_xy[::-1])) / cell_size_m).astype(jnp.int32)
        step = fmm_action(state.inputs.field, cell, obs.pose[2], 0.0, cell_size_m)
        action = jnp.where(step.reachable, step.action, ACTIONS.stop)
        ovg, node_xy, decide = grow(state, obs, key) if build else (state.ovg, state.node_xy, state.t == 0)
        return OracleState(
            inputs=state.inputs,
            ovg=ovg,
            node_xy=node_xy,
            decisions=state.decisions + decide.astype(jnp.int32),
            t=state.t + 1,
        ), action.astype(jnp.int32)

    return Policy(init, act)
