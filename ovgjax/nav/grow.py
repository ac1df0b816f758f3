"""The OVG update an agent makes on reaching a place (shared by every OVG agent).

On arriving at its estimated position ``xy`` the agent adds (or merges into)
a visited node there, joined to the node it came from; fills that node's 12
placeholders from the encoded panorama; expands the candidates that the front
depth's local map shows free; gives each new candidate the view looking at
it; and links the panoramic directions that the depth shows navigable.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ovgjax.ovg import graph
from ovgjax.ovg.local_map import LocalMapSpec, local_map
from ovgjax.sim.render import CameraSpec, panorama_headings


def select(flag: jax.Array, new, old):
    """``new`` where the scalar ``flag`` holds, else ``old`` (any pytree); a
    leaf that is the same array in both is passed on as it is."""
    return jax.tree_util.tree_map(lambda a, b: a if a is b else jnp.where(flag, a, b), new, old)


def arrive(
    ovg: graph.OVG,
    spec: graph.OVGSpec,
    map_spec: LocalMapSpec,
    camera: CameraSpec,
    encoder,
    obs,
    xy: jax.Array,
    heading: jax.Array,
    key: jax.Array,
    t: jax.Array,
    new_node: jax.Array,
    reached: jax.Array | int = -1,
) -> graph.OVG:
    """The OVG after arriving at ``xy`` (start frame) facing ``heading``.

    Args:
      obs: the simulator's Observation (front depth and panorama are used);
      encoder: ``encode(view, key) -> float32[D]``; t: the step;
      new_node: bool[]; False updates the current node where it is (the
        start, or a place already in the graph);
      reached: int32[] the node the agent has just reached (-1: none): the
        arrival is at that node, not at a nearer one within the merge radius,
        so a reached candidate becomes visited.
    """
    moved, node = graph.add_node(ovg, xy, spec.merge_radius_m, t, reached)
    moved = graph.visit(graph.connect(moved, ovg.current, node, t), node, t)
    ovg = select(new_node, moved, ovg)
    headings = panorama_headings(heading)
    feats = jax.vmap(encoder, in_axes=(0, None))(obs.panorama, key)
    ovg = graph.observe_visited(ovg, ovg.current, feats, headings, t)
    lmap = local_map(obs.front.depth, camera, map_spec)
    ovg, added = graph.expand(ovg, spec, lmap, map_spec, heading, t)
    ovg = graph.observe_candidates(ovg, added, feats, headings, t)
    if spec.panorama_candidates:
        ovg, around = graph.expand_panorama(ovg, spec, obs.panorama.depth, headings, t)
        ovg = graph.observe_candidates(ovg, around, feats, headings, t)
    return graph.panorama_links(ovg, spec, obs.panorama.depth, headings, t)
