"""Pictures and rerun recordings of evaluated OVG-Nav episodes.

Recording is a configuration of the evaluation rollout: it keeps, per step,
the front RGB-D, the panorama and the agent's decision state
(:func:`nav_trace`; :func:`nav_trace_of` for a few rows of a scored batch),
and the final OVG, whose per-node and per-edge times give the graph at
every earlier step. In a gated rollout the panorama is rendered only for a
decision, so the recording shows the one of the agent's last decision.
The recording shows the house (its boxes in 3-D and the top-down map), the
true and estimated trajectories,
the OVG over time with the paper's node colours (visited green, candidate
blue, current red, subgoal yellow) and predicted values, and the camera
images. The picture is :func:`ovgjax.viz.ovg.draw_ovg` with the
agent's own roles and both paths.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax import geometry
from ovgjax.config import GOAL_CATEGORIES
from ovgjax.files import write_image
from ovgjax.ovg import graph
from ovgjax.viz.ovg import COLOURS_BGR, draw_ovg
from ovgjax.viz.topdown import draw_house


def nav_trace(obs, pstate) -> dict:
    """Per-step record of an OVG-Nav batch (the rollout's ``trace``)."""
    return {
        "rgb": obs.front.rgb,
        "depth": obs.front.depth,
        "pano": obs.panorama.rgb,
        "current": pstate.ovg.current,
        "subgoal": pstate.subgoal,
        "target": pstate.target,
        "values": pstate.values,
        "last_mile": pstate.last_mile,
    }


def keep_recording(out) -> dict:
    """``keep`` for :func:`ovgjax.eval.run.run_episodes` with :func:`nav_trace`:
    every row's :func:`recording_of`, episode-major."""
    return recording_of(out)


def nav_trace_of(rows):
    """:func:`nav_trace` of the batch rows ``rows`` alone (the recorded
    environments of a scored batch): leaves [k, ...] a step."""
    idx = np.asarray(rows)
    return lambda obs, pstate: jax.tree_util.tree_map(lambda x: x[idx], nav_trace(obs, pstate))


def recording_of(out, rows=None) -> dict:
    """What :func:`record_episodes` reads, one entry a row: trajectories,
    ``stop_step``, the per-step trace and the final OVG of the batch rows
    ``rows`` (None: every row) of a rollout traced with ``nav_trace_of(rows)``
    (every row: with :func:`nav_trace`)."""
    idx = slice(None) if rows is None else np.asarray(rows)
    swap = lambda x: np.swapaxes(np.asarray(x), 0, 1)  # noqa: E731
    kept = {k: swap(getattr(out, k))[idx] for k in ("poses", "est_poses", "actions")}
    kept["stop_step"] = np.asarray(out.stop_step)[idx]
    kept.update({f"trace_{k}": swap(v) for k, v in out.trace.items()})  # already the traced rows alone
    kept.update({f"ovg_{k}": np.asarray(v)[idx] for k, v in out.policy_state.ovg._asdict().items()})
    return kept


def _held(frames: np.ndarray) -> np.ndarray:
    """``frames`` [T, ...] with each blank frame (all zeros: no panorama was
    rendered that step, gated) replaced by the last one before it."""
    out = np.array(frames)
    blank = ~out.reshape(len(out), -1).any(axis=1)
    for t in np.flatnonzero(blank):
        if t:
            out[t] = out[t - 1]
    return out


def _ovg_of(res: dict, i: int) -> graph.OVG:
    return graph.OVG(**{f: res[f"ovg_{f}"][i] for f in graph.OVG._fields})


def draw_episode(prep, res: dict, i: int, px_per_m: float = 60.0) -> np.ndarray:
    """uint8 BGR: house map, true (purple) and estimated (orange) paths, the
    final OVG with the roles and values of the agent's last decision."""
    steps = int(min(res["stop_step"][i] + 1, res["poses"].shape[1] - 1))
    true, est = res["poses"][i][: steps + 1], res["est_poses"][i][: steps + 1]
    ovg = _ovg_of(res, i)
    last = max(steps - 1, 0)
    current, sub = int(res["trace_current"][i][last]), int(res["trace_subgoal"][i][last])
    visited = np.asarray(ovg.visited)
    roles = [
        "current" if k == current else "subgoal" if k == sub else "visited" if visited[k] else "candidate"
        for k in range(int(np.asarray(ovg.valid).sum()))
    ]
    return draw_ovg(
        prep,
        ovg,
        true[0],
        true,
        res["trace_values"][i][last],
        px_per_m,
        roles=roles,
        extra_paths=((est, (40, 140, 240)),),
    )


def record_episode(path: str | Path, prep, episode, res: dict, i: int, name: str) -> Path:
    """Write the rerun recording of episode ``i`` of ``res`` (see module doc)."""
    import rerun as rr

    from ovgjax.viz import record

    rec = record.new_recording(name)
    record.log_house(rec, prep.house, draw_house(prep.house, prep.grids))
    steps = int(min(res["stop_step"][i] + 1, res["poses"].shape[1] - 1))
    true, est = res["poses"][i], res["est_poses"][i]
    ovg = _ovg_of(res, i)
    start = true[0]
    world = np.asarray(geometry.start_frame_to_world(jnp.asarray(ovg.pos), jnp.asarray(start)))
    node_t, visit_t, edge_t = np.asarray(ovg.node_time), np.asarray(ovg.visit_time), np.asarray(ovg.edge_time)
    edges = np.asarray(ovg.edges)
    rgb_of = {k: v[::-1] for k, v in COLOURS_BGR.items()}
    panoramas = _held(res["trace_pano"][i])
    rec.log(
        "episode",
        rr.TextDocument(f"goal {GOAL_CATEGORIES[episode.goal_category]}, geodesic {episode.geodesic_distance_m:.2f} m"),
        static=True,
    )
    for t in range(steps):
        rec.set_time("step", sequence=t)
        rec.log(
            "agent/true", rr.LineStrips3D([np.c_[true[: t + 1, :2], np.full(t + 1, 0.05)]], colors=[(160, 60, 120)])
        )
        rec.log(
            "agent/estimated", rr.LineStrips3D([np.c_[est[: t + 1, :2], np.full(t + 1, 0.07)]], colors=[(240, 140, 40)])
        )
        alive = (node_t >= 0) & (node_t <= t)
        idx = np.flatnonzero(alive)
        cur, sub = int(res["trace_current"][i][t]), int(res["trace_subgoal"][i][t])
        values = res["trace_values"][i][t]
        roles = [
            "current" if k == cur else "subgoal" if k == sub else "visited" if 0 <= visit_t[k] <= t else "candidate"
            for k in idx
        ]
        rec.log(
            "ovg/nodes",
            rr.Points3D(
                np.c_[world[idx], np.full(len(idx), 0.3)],
                colors=[rgb_of[r] for r in roles],
                radii=0.12,
                labels=[f"{values[k]:.2f}" for k in idx],
            ),
        )
        live = (edge_t >= 0) & (edge_t <= t) & (edges > 0)
        strips = [[[*world[a], 0.3], [*world[b], 0.3]] for a, b in zip(*np.nonzero(np.triu(live)))]
        rec.log("ovg/edges", rr.LineStrips3D(strips, colors=[(90, 90, 90)]))
        rec.log("camera/rgb", rr.Image(res["trace_rgb"][i][t]))
        rec.log("camera/depth", rr.DepthImage(res["trace_depth"][i][t], meter=1.0))
        rec.log("camera/panorama", rr.Image(np.concatenate(list(panoramas[t]), axis=1)))
    rec.flush()
    return record.save(rec, path)


def record_episodes(folder: str | Path, episodes, houses, res: dict, name: str) -> list[Path]:
    """A PNG and a recording for every episode in ``res`` (from ``keep_recording``)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for i, e in enumerate(episodes):
        prep = houses[e.house_seed]
        png = folder / f"{name}_{e.episode_id}.png"
        write_image(png, draw_episode(prep, res, i))
        written += [
            png,
            record_episode(folder / f"{name}_{e.episode_id}.rrd", prep, e, res, i, f"{name}_{e.episode_id}"),
        ]
    return written


__all__ = [
    "draw_episode",
    "keep_recording",
    "nav_trace",
    "nav_trace_of",
    "record_episode",
    "record_episodes",
    "recording_of",
]
