"""``ovgjax bench odometry``: visual odometry's frame pairs/s, drift and fallbacks.

The shortest-path oracle drives a batch of tiny validation episodes in the
noisy setting (actuation and depth noise on, the default 160x120 camera) and
keeps every front frame; then each keypoint choice of
``ovgjax.nav.odometry`` (SIFT, the default, and ORB) estimates the motion
between consecutive frames as the estimator does (keypoints of a frame kept
for the next pair, a pair with too few inliers falling back to the action's
nominal motion). Reported per choice: frame pairs/s on one thread and on
every core (episodes spread over threads, as the rollout's callback spreads
a batch), the share of pairs that fell back, and the drift: the position
error at the episode's end per metre travelled (median and 90th percentile
over episodes) and the heading error per metre. Dead reckoning (the nominal
motion of every action) is the row to beat.

    python experiments/bench_odometry.py [--episodes 8] [--steps 80]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.benchmark import machine_info, markdown_table, write_json
from ovgjax.cli.checks import positive_int
from ovgjax.config import ACTIONS
from ovgjax.geometry import rotate
from ovgjax.nav.odometry import MIN_INLIERS, _Keypoints, _nominal
from ovgjax.nav.oracle import OracleInputs, make_oracle_policy
from ovgjax.rollout import batch_inputs, fit_boxes, make_rollout
from ovgjax.scene import PRESETS, generate_split
from ovgjax.sim import SimConfig, SimParams, make_sim


def drive(episodes: int, steps: int, seed: int) -> dict[str, np.ndarray]:
    """Front frames, true poses and actions of the oracle in the noisy setting."""
    eps, houses, _ = generate_split(PRESETS["tiny"], "val")
    eps = sorted(eps, key=lambda e: -e.geodesic_distance_m)[:episodes]
    cfg = fit_boxes(SimConfig(), eps, houses)
    scenes, starts, fields, t = batch_inputs(eps, houses, cfg)
    policy = make_oracle_policy(t.origin_xy, t.cell_size_m, cfg.camera)
    run = make_rollout(make_sim(cfg), policy, steps, trace=lambda obs, ps: (obs.front.rgb, obs.front.depth))
    n = len(eps)
    params = SimParams(jnp.ones(n), jnp.ones(n))
    out = run(scenes, starts, params, OracleInputs(fields, starts), jax.random.key(seed))
    rgb, depth = (np.swapaxes(np.asarray(x), 0, 1) for x in out.trace)
    return {
        "rgb": rgb,
        "depth": depth,
        "poses": np.swapaxes(np.asarray(out.poses), 0, 1),
        "actions": np.swapaxes(np.asarray(out.actions), 0, 1),
        "camera": cfg.camera,
    }


def episode_pairs(actions: np.ndarray) -> int:
    """Frame pairs of one episode: the moves before its first stop (the last
    recorded frame has no successor)."""
    stops = np.flatnonzero(actions == ACTIONS.stop)
    end = int(stops[0]) if len(stops) else len(actions)
    return min(end, len(actions) - 1)


def estimate(kind: str | None, camera, rgb, depth, actions) -> tuple[np.ndarray, int, int]:
    """(relative motions float[P, 3], fallbacks, pairs) of one episode; kind
    None is dead reckoning."""
    p = episode_pairs(actions)
    rel = np.zeros((p, 3))
    fallbacks = 0
    kp = _Keypoints(camera, kind) if kind else None
    feats = kp.detect(rgb[0]) if kp else None
    for i in range(p):
        inliers = 0
        if kp is not None:
            nxt = kp.detect(rgb[i + 1])
            r, inliers = kp.relative(feats, depth[i], nxt)
            feats = nxt
        if inliers < MIN_INLIERS:
            r = _nominal(int(actions[i]))
            fallbacks += kind is not None
        rel[i] = r
    return rel, fallbacks, p


def drift(rel: np.ndarray, poses: np.ndarray) -> tuple[float, float, float]:
    """(position error m, heading error rad, path m) at the episode's end."""
    est = poses[0].astype(np.float64).copy()
    for r in rel:
        est[:2] += rotate(r[:2], est[2], np)
        est[2] += r[2]
    true = poses[len(rel)]
    path = float(np.linalg.norm(np.diff(poses[: len(rel) + 1, :2], axis=0), axis=-1).sum())
    return float(np.linalg.norm(est[:2] - true[:2])), abs(float((est[2] - true[2] + np.pi) % (2 * np.pi) - np.pi)), path


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(
        prog="ovgjax bench odometry",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description=__doc__.split("\n")[0],
    )
    parser.add_argument("--out", default="results/bench/odometry.json", help="JSON file to write")
    parser.add_argument("--episodes", type=positive_int, default=8, help="tiny validation episodes (the longest)")
    parser.add_argument("--steps", type=positive_int, default=80, help="steps of each episode driven")
    parser.add_argument("--threads", type=positive_int, default=os.cpu_count() or 1, help="threads of the parallel run")
    parser.add_argument("--seed", type=int, default=0, help="seed of the noisy rollout")
    args = parser.parse_args(argv)
    print(f"driving {args.episodes} episodes for {args.steps} steps (noisy, 160x120)", file=sys.stderr, flush=True)
    d = drive(args.episodes, args.steps, args.seed)
    cam, n = d["camera"], d["rgb"].shape[0]
    rows, results = [], []
    import cv2

    for kind in ("sift", "orb", None):
        name = kind or "dead reckoning"
        t0 = time.perf_counter()
        single = [estimate(kind, cam, d["rgb"][i], d["depth"][i], d["actions"][i]) for i in range(n)]
        one_s = time.perf_counter() - t0
        pairs = sum(s[2] for s in single)
        many_s = None
        if kind is not None and args.threads > 1:
            cv2.setNumThreads(1)
            t0 = time.perf_counter()
            with ThreadPoolExecutor(args.threads) as pool:
                list(pool.map(lambda i: estimate(kind, cam, d["rgb"][i], d["depth"][i], d["actions"][i]), range(n)))
            many_s = time.perf_counter() - t0
        errs = [drift(rel, d["poses"][i]) for i, (rel, _, _) in enumerate(single)]
        per_m = np.array([e[0] / max(e[2], 1e-9) for e in errs])
        yaw_per_m = np.array([np.degrees(e[1]) / max(e[2], 1e-9) for e in errs])
        fallbacks = sum(s[1] for s in single)
        r = {
            "keypoints": name,
            "pairs": pairs,
            "pairs_per_s_one_thread": pairs / one_s if kind else None,
            "pairs_per_s_threads": None if many_s is None else pairs / many_s,
            "threads": args.threads,
            "fallback_share": fallbacks / max(pairs, 1) if kind else None,
            "drift_cm_per_m_median": float(np.median(per_m) * 100),
            "drift_cm_per_m_p90": float(np.percentile(per_m, 90) * 100),
            "heading_deg_per_m_median": float(np.median(yaw_per_m)),
            "path_m": float(sum(e[2] for e in errs)),
        }
        results.append(r)
        rows.append(
            [
                name,
                pairs,
                "-" if r["pairs_per_s_one_thread"] is None else r["pairs_per_s_one_thread"],
                "-" if r["pairs_per_s_threads"] is None else r["pairs_per_s_threads"],
                "-" if r["fallback_share"] is None else f"{r['fallback_share']:.1%}",
                r["drift_cm_per_m_median"],
                r["drift_cm_per_m_p90"],
                r["heading_deg_per_m_median"],
            ]
        )
        print(f"  {name}: {pairs} pairs", file=sys.stderr, flush=True)
    table = markdown_table(
        [
            "keypoints",
            "frame pairs",
            "pairs/s, 1 thread",
            f"pairs/s, {args.threads} threads",
            "fell back",
            "drift cm/m (median)",
            "drift cm/m (p90)",
            "heading deg/m (median)",
        ],
        rows,
    )
    machine = machine_info()
    print(
        f"\nmachine: {machine['processor']}, {machine['cpu_count']} cores; OpenCV {cv2.__version__}; "
        f"{n} tiny episodes, noisy, camera {cam.width}x{cam.height}"
    )
    print(table)
    payload = {"benchmark": "odometry", "machine": machine, "results": results, "table": table}
    print(f"\nwrote {write_json(args.out, payload)}")
    return payload


if __name__ == "__main__":
    main()
