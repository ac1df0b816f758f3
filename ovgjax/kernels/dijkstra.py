"""Single-source shortest paths on a padded dense graph, jitted.

Global navigation plans on the OVG, a graph of at most ``max_nodes`` nodes
stored as a dense [N, N] weight matrix. Dijkstra's algorithm with a dense
frontier is N iterations of "settle the closest unsettled node, relax its row",
each O(N): branchless, a ``fori_loop`` of static length, vmappable.

Conventions shared by every function here:
  * ``weights[u, v]`` is the length of the directed edge u -> v, +inf where
    there is none (so an edge of length 0 is a real edge). Weights must be
    non-negative.
  * ``pred[v]`` is the node before v on a shortest path; ``pred[source] ==
    source``; ``pred[v] == -1`` where v is unreachable (or padding).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

_INF = float("inf")


@jax.jit
def dijkstra(weights: jax.Array, valid: jax.Array, source: jax.Array | int) -> tuple[jax.Array, jax.Array]:
    """Shortest distances and predecessors from ``source``.

    Args:
      weights: float32[N, N] non-negative edge lengths (metres), +inf = no edge.
      valid: bool[N], False for padding nodes; they are never reached and never
        relax anything.
      source: int32[] source node. An invalid source reaches nothing.

    Returns:
      dist: float32[N] path lengths; +inf where unreachable or invalid.
      pred: int32[N] predecessors (module conventions); -1 where unreachable.
    """
    weights = jnp.asarray(weights, jnp.float32)
    valid = jnp.asarray(valid, bool)
    n = weights.shape[0]
    source = jnp.asarray(source, jnp.int32)
    idx = jnp.arange(n, dtype=jnp.int32)
    # Edges touching padding do not exist; self-loops never shorten a path.
    w = jnp.where(valid[:, None] & valid[None, :], weights, _INF)
    is_src = (idx == source) & valid
    dist = jnp.where(is_src, 0.0, _INF).astype(jnp.float32)
    pred = jnp.where(is_src, source, -1).astype(jnp.int32)
    settled = jnp.zeros((n,), bool)

    def body(_, carry):
        dist, pred, settled = carry
        frontier = jnp.where(settled, _INF, dist)
        u = jnp.argmin(frontier).astype(jnp.int32)
        live = jnp.isfinite(frontier[u])  # False once everything reachable is done
        settled = settled.at[u].set(settled[u] | live)
        through_u = dist[u] + w[u]
        better = live & (through_u < dist) & ~settled
        dist = jnp.where(better, through_u, dist)
        pred = jnp.where(better, u, pred)
        return dist, pred, settled

    dist, pred, _ = jax.lax.fori_loop(0, n, body, (dist, pred, settled))
    return dist, pred


@functools.partial(jax.jit, static_argnames=("max_len",))
def shortest_path(pred: jax.Array, target: jax.Array | int, max_len: int) -> jax.Array:
    """The node sequence source -> target read from ``pred``.

    Args:
      pred: int32[N] predecessors from :func:`dijkstra`.
      target: int32[] node to reach.
      max_len: static length of the output (number of nodes, source and target
        included).

    Returns:
      int32[max_len]: path[0] is the source, path[k] the target, the rest -1.
      All -1 when the target is unreachable or the path has more than
      ``max_len`` nodes.
    """
    pred = jnp.asarray(pred, jnp.int32)
    target = jnp.asarray(target, jnp.int32)

    def walk(node, _):
        # node == -1 once the walk has passed the source (or never started).
        nxt = jnp.where(node < 0, -1, pred[jnp.maximum(node, 0)])
        done = (node >= 0) & (nxt == node)  # node is the source
        return jnp.where(done, -1, nxt), node

    _, backwards = jax.lax.scan(walk, target, None, length=max_len)
    length = jnp.sum(backwards >= 0)
    last = backwards[jnp.maximum(length - 1, 0)]
    complete = (length > 0) & (pred[jnp.maximum(last, 0)] == last)
    i = jnp.arange(max_len)
    forwards = backwards[jnp.clip(length - 1 - i, 0, max_len - 1)]
    return jnp.where(complete & (i < length), forwards, -1).astype(jnp.int32)


@jax.jit
def first_hop(pred: jax.Array, target: jax.Array | int) -> jax.Array:
    """The node after the source on the shortest path to ``target``.

    Args:
      pred: int32[N] predecessors from :func:`dijkstra`.
      target: int32[] node to reach.

    Returns:
      int32[]: the first hop; the target itself when it is the source or one
      edge away; -1 when it is unreachable.
    """
    path = shortest_path(pred, target, pred.shape[0])
    return jnp.where(path[1] >= 0, path[1], path[0])
