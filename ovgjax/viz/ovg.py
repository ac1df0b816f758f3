"""An OVG over the house map: built along an oracle path, drawn as in the paper's figures.

The OVG comes from the project's one rollout with the shortest-path oracle
acting, exactly as data collection grows it. Node colours as in the paper:
visited green, candidates blue, current red, next subgoal (the candidate of
highest oracle object value) yellow.
"""

from __future__ import annotations

import cv2
import jax
import jax.numpy as jnp
import numpy as np

from ovgjax import geometry
from ovgjax.nav.oracle import OracleInputs, make_oracle_policy
from ovgjax.ovg import graph
from ovgjax.perception import make_encoder, object_value_labels, text_table
from ovgjax.rollout import batch_inputs, make_rollout
from ovgjax.scene import HouseConfig, Preset, prepare_house, sample_episodes
from ovgjax.sim import SimConfig, SimParams, make_sim
from ovgjax.viz.topdown import draw_house

COLOURS_BGR = {
    "visited": (60, 170, 60),
    "candidate": (200, 110, 30),
    "current": (40, 40, 220),
    "subgoal": (0, 215, 255),
}


def build_along_oracle(seed: int, steps: int, max_rooms: int = 5):
    """Run the rollout with the oracle growing an OVG (ground-truth pose).

    Returns:
      (prepared house, episode, OVG, start pose float32[3], trajectory
      float32[T, 3] up to the stop, oracle values float32[N]).
    """
    house_cfg = HouseConfig(max_rooms=max_rooms)
    prep = prepare_house(seed, house_cfg)
    eps = sample_episodes(prep, 1, Preset("view", 0, 0, 0, 0, house=house_cfg), np.random.default_rng(seed), "view-")
    if not eps:
        raise SystemExit(f"house {seed} has no valid episode")
    ep = eps[0]
    table = text_table()
    cfg = SimConfig()
    t = prep.grids.transform
    scenes, starts, fields, _ = batch_inputs([ep], {seed: prep}, cfg)
    policy = make_oracle_policy(
        t.origin_xy, t.cell_size_m, cfg.camera, make_encoder(table), graph.OVGSpec(feat_dim=table.dim)
    )
    run = make_rollout(make_sim(cfg), policy, steps)
    out = run(scenes, starts, SimParams(jnp.zeros(1), jnp.zeros(1)), OracleInputs(fields, starts), jax.random.key(seed))
    ovg = jax.tree_util.tree_map(lambda x: x[0], out.policy_state.ovg)
    trajectory = np.asarray(out.poses[: int(out.stop_step[0]) + 1, 0])
    values = object_value_labels(ovg, fields[0], t.origin_xy, t.cell_size_m, starts[0])[0]
    return prep, ep, ovg, np.asarray(starts[0]), trajectory, np.asarray(values)


def node_roles(ovg, values: np.ndarray) -> list[str]:
    """'visited' / 'candidate' / 'current' / 'subgoal' for each valid node."""
    valid, visited = np.asarray(ovg.valid), np.asarray(ovg.visited)
    cand = valid & ~visited
    sub = int(np.argmax(np.where(cand, values, -1))) if cand.any() else -1
    roles = []
    for i in range(int(valid.sum())):
        roles.append(
            "current" if i == int(ovg.current) else "subgoal" if i == sub else "visited" if visited[i] else "candidate"
        )
    return roles


def draw_ovg(
    prep,
    ovg,
    start: np.ndarray,
    trajectory: np.ndarray,
    values: np.ndarray,
    px_per_m: float = 60.0,
    roles: list[str] | None = None,
    extra_paths: tuple[tuple[np.ndarray, tuple[int, int, int]], ...] = (),
) -> np.ndarray:
    """uint8 BGR: the house map with the trajectory and the OVG on top.

    Args:
      roles: each valid node's role (default :func:`node_roles`: the subgoal
        is the best-valued candidate); extra_paths: (points [T, 2+], BGR
        colour) drawn under the trajectory (an estimated path, say).
    """
    img = draw_house(prep.house, prep.grids, px_per_m, labels=False)
    margin, h = 0.6, img.shape[0]

    def px(xy):
        return (int((xy[0] + margin) * px_per_m), int(h - (xy[1] + margin) * px_per_m))

    n = int(np.asarray(ovg.valid).sum())
    world = np.asarray(geometry.start_frame_to_world(jnp.asarray(ovg.pos[:n]), jnp.asarray(start)))
    for path, colour in (*extra_paths, (trajectory, (120, 60, 160))):
        for a, b in zip(path[:-1], path[1:]):
            cv2.line(img, px(a), px(b), colour, 2, cv2.LINE_AA)
    edges = np.asarray(ovg.edges)[:n, :n]
    for i, j in zip(*np.nonzero(np.triu(edges))):
        cv2.line(img, px(world[i]), px(world[j]), (90, 90, 90), 1, cv2.LINE_AA)
    for i, role in enumerate(roles if roles is not None else node_roles(ovg, values)):
        cv2.circle(img, px(world[i]), 7, COLOURS_BGR[role], -1, cv2.LINE_AA)
        cv2.circle(img, px(world[i]), 7, (30, 30, 30), 1, cv2.LINE_AA)
        cv2.putText(
            img,
            f"{values[i]:.2f}",
            (px(world[i])[0] + 8, px(world[i])[1] - 6),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.33,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
    x, y = img.shape[1] - 160, img.shape[0] - 110
    for k, (role, col) in enumerate(COLOURS_BGR.items()):
        cv2.circle(img, (x + 7, y + 20 * k), 6, col, -1)
        cv2.putText(img, role, (x + 20, y + 4 + 20 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return img
