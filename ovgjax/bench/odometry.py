"""``ovgjax bench odometry``: visual odometry's frame pairs/s, drift and fallbacks.

The shortest-path oracle (or, ``--driver random-walk``, a random walk that
keeps running into walls and furniture) drives a batch of tiny validation
episodes in the noisy setting (actuation and depth noise on, the default 160x120 camera) and
keeps every front frame; then each estimator of ``ovgjax.nav.odometry``
estimates the motion between consecutive frames, through the estimator the
rollout runs (one batched update a step): depth ICP on the device (the
default) and the keypoint estimators on the host, SIFT and ORB (keypoints of
a frame kept for the next pair, a pair with too few inliers falling back to
the action's nominal motion). Reported per estimator: frame pairs/s (the
host estimators on one thread and on every core, episodes spread over
threads as the rollout's callback spreads a batch; depth ICP as one batched
update of ``--rate-batch`` pairs tiled from the driven frames), the share of
pairs that fell back, and the drift: the position error at the episode's
end per metre travelled (median and 90th percentile over episodes) and the
heading error per metre. Dead reckoning (the nominal motion of every action)
is the row to beat.

    ovgjax bench odometry [--episodes 8] [--steps 80] [--rate-batch 64]
"""

from __future__ import annotations

import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.bench import bench_parser, finish
from ovgjax.benchmark import machine_info, markdown_table, time_call
from ovgjax.checks import fail_unwritable, positive_int, seed_int
from ovgjax.config import ACTIONS
from ovgjax.geometry import rotate
from ovgjax.nav.odometry import _nominal, make_odometry
from ovgjax.nav.oracle import OracleInputs, make_oracle_policy
from ovgjax.rollout import Policy, batch_inputs, fit_boxes, make_rollout
from ovgjax.scene import PRESETS, generate_split
from ovgjax.sim import Observation, SimParams, View, make_sim
from ovgjax.sim.env import sim_config


def random_walk() -> Policy:
    """Forward 60% of the steps, each turn 20%, never stop: it runs into
    walls and furniture, and slides along them, far more than the oracle."""
    logits = jnp.log(jnp.array([1e-9, 0.6, 0.2, 0.2]))

    def act(state, obs, key):
        return state, jax.random.categorical(key, logits).astype(jnp.int32)

    return Policy(lambda inputs, key: jnp.int32(0), act)


def drive(episodes: int, steps: int, seed: int, driver: str = "oracle", small: bool = False) -> dict[str, np.ndarray]:
    """Front frames, true poses and actions of the oracle (or a random walk)
    in the noisy setting (``small``: the 64x48 camera of ``--small-cameras``)."""
    eps, houses, _ = generate_split(PRESETS["tiny"], "val")
    eps = sorted(eps, key=lambda e: -e.geodesic_distance_m)[:episodes]
    cfg = fit_boxes(sim_config(small), eps, houses)
    scenes, starts, fields, t = batch_inputs(eps, houses, cfg)
    n = len(eps)
    if driver == "oracle":
        policy, inputs = make_oracle_policy(t.origin_xy, t.cell_size_m, cfg.camera), OracleInputs(fields, starts)
    else:
        policy, inputs = random_walk(), jnp.zeros(n, jnp.int32)
    run = make_rollout(make_sim(cfg), policy, steps, trace=lambda obs, ps: (obs.front.rgb, obs.front.depth))
    params = SimParams(jnp.ones(n), jnp.ones(n))
    out = run(scenes, starts, params, inputs, jax.random.key(seed))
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


def _front(rgb, depth) -> Observation:
    """An Observation holding only front frames (what the estimators read)."""
    view = View(None if rgb is None else jnp.asarray(rgb), jnp.asarray(depth), None, None, None, None)
    return Observation(view, None, None)


def _frame(d: dict, t) -> Observation:
    return _front(d["rgb"][:, t], d["depth"][:, t])


def odometry_poses(kind: str, threads: int, d: dict) -> tuple[np.ndarray, dict]:
    """(estimated poses float[B, T, 3], stats: frames and fallbacks, and for
    a host estimator its seconds) of the driven batch, through
    ``make_odometry``'s estimator, one update a step as the rollout calls it
    (stopped episodes pass no pair)."""
    est, stats = make_odometry(kind, d["camera"], threads)
    update = jax.jit(est.update) if kind == "depth" else est.update
    state = est.init(jnp.asarray(d["poses"][:, 0], jnp.float32), _frame(d, 0))
    poses = [d["poses"][:, 0]]
    for t in range(d["rgb"].shape[1] - 1):
        state, pose = update(state, _frame(d, t + 1), jnp.asarray(d["actions"][:, t], jnp.int32))
        poses.append(np.asarray(pose))
    if est.counts is not None:
        moves, fallbacks = (int(np.asarray(x).sum()) for x in est.counts(state))
        stats = {"frames": moves, "fallbacks": fallbacks}
    return np.stack(poses, 1), stats


def batched_rate(d: dict, batch: int, repeats: int) -> float:
    """Depth ICP's frame pairs/s as one batched update of ``batch`` pairs
    (the driven frames tiled; each pair a move)."""
    est, _ = make_odometry("depth", d["camera"])
    n, frames = d["rgb"].shape[:2]
    env = np.arange(batch) % n
    step = (np.arange(batch) // n) % (frames - 1)
    state = est.init(jnp.asarray(d["poses"][env, step], jnp.float32), _front(None, d["depth"][env, step]))
    obs = _front(None, d["depth"][env, step + 1])
    taken = d["actions"][env, step]
    moves = jnp.asarray(np.where(taken == ACTIONS.stop, ACTIONS.move_forward, taken))
    update = jax.jit(est.update)
    t = time_call(lambda: update(state, obs, moves), repeats, 30.0)
    return batch / t["median_s"]


def dead_reckoning_poses(d: dict) -> np.ndarray:
    """float[B, T, 3]: every action's nominal motion from the start pose."""
    out = d["poses"][:, :1].astype(np.float64).repeat(d["rgb"].shape[1], 1)
    for t in range(1, out.shape[1]):
        rel = np.array([_nominal(int(a)) for a in d["actions"][:, t - 1]])
        out[:, t, :2] = out[:, t - 1, :2] + rotate(rel[:, :2], out[:, t - 1, 2], np)
        out[:, t, 2] = out[:, t - 1, 2] + rel[:, 2]
    return out


def drift(est: np.ndarray, poses: np.ndarray, pairs: int) -> tuple[float, float, float]:
    """(position error m, heading error rad, path m) of one episode after its ``pairs`` moves."""
    e, true = est[pairs], poses[pairs]
    path = float(np.linalg.norm(np.diff(poses[: pairs + 1, :2], axis=0), axis=-1).sum())
    return float(np.linalg.norm(e[:2] - true[:2])), abs(float((e[2] - true[2] + np.pi) % (2 * np.pi) - np.pi)), path


def _estimator_result(
    kind, name: str, d: dict, pairs_of: list, threads_max: int, rate_batch: int, repeats: int
) -> dict:
    """One pose estimator (``kind``; None: dead reckoning) over the driven
    episodes ``d``: its rates (one thread, ``threads_max`` threads, batched)
    and its drift per metre against the true poses."""
    rates, batched = {}, None
    if kind is None:
        est = dead_reckoning_poses(d)
    elif kind == "depth":
        est, stats = odometry_poses(kind, 1, d)
        batched = batched_rate(d, rate_batch, repeats)
    else:
        for threads in sorted({1, threads_max}):
            est, stats = odometry_poses(kind, threads, d)
            rates[threads] = stats["frames"] / max(stats["seconds"], 1e-9)
    pairs = sum(pairs_of)
    errs = [drift(est[i], d["poses"][i], pairs_of[i]) for i in range(len(pairs_of))]
    per_m = np.array([e[0] / max(e[2], 1e-9) for e in errs])
    yaw_per_m = np.array([np.degrees(e[1]) / max(e[2], 1e-9) for e in errs])
    return {
        "estimator": name,
        "pairs": pairs,
        "pairs_per_s_one_thread": rates.get(1),
        "pairs_per_s_threads": rates.get(threads_max) if threads_max > 1 else None,
        "threads": threads_max,
        "pairs_per_s_batched": batched,
        "rate_batch": rate_batch if batched else None,
        "fallback_share": stats["fallbacks"] / max(stats["frames"], 1) if kind else None,
        "drift_cm_per_m_median": float(np.median(per_m) * 100),
        "drift_cm_per_m_p90": float(np.percentile(per_m, 90) * 100),
        "heading_deg_per_m_median": float(np.median(yaw_per_m)),
        "path_m": float(sum(e[2] for e in errs)),
    }


def _parser():
    parser = bench_parser(
        "odometry",
        __doc__,
        "results/bench/odometry.json",
        steps=(80, "steps of each episode driven"),
        repeats=(5, "timed batched updates (the median is reported)"),
    )
    parser.add_argument("--episodes", type=positive_int, default=8, help="tiny validation episodes (the longest)")
    parser.add_argument("--threads", type=positive_int, default=os.cpu_count() or 1, help="threads of the parallel run")
    parser.add_argument("--seed", type=seed_int, default=0, help="seed of the noisy rollout")
    parser.add_argument("--small-cameras", action="store_true", help="the 64x48 front camera (CPU runs)")
    parser.add_argument(
        "--driver",
        choices=("oracle", "random-walk"),
        default="oracle",
        help="who drives: the shortest-path oracle, or a random walk (forward 60%%, turns 20%% each) that "
        "keeps running into things",
    )
    parser.add_argument(
        "--rate-batch", type=positive_int, default=None, help="pairs of depth ICP's batched update (64 CPU, 4096 GPU)"
    )
    return parser


def _table(results: list[dict], threads: int, rate_batch: int) -> str:
    dash = lambda x, f=lambda v: v: "-" if x is None else f(x)
    rows = [
        [
            r["estimator"],
            r["pairs"],
            dash(r["pairs_per_s_one_thread"]),
            dash(r["pairs_per_s_threads"]),
            dash(r["pairs_per_s_batched"]),
            dash(r["fallback_share"], lambda v: f"{v:.1%}"),
            r["drift_cm_per_m_median"],
            r["drift_cm_per_m_p90"],
            r["heading_deg_per_m_median"],
        ]
        for r in results
    ]
    head = [
        "estimator",
        "frame pairs",
        "pairs/s, 1 thread",
        f"pairs/s, {threads} threads",
        f"pairs/s, batch of {rate_batch}",
        "fell back",
        "drift cm/m (median)",
        "drift cm/m (p90)",
        "heading deg/m (median)",
    ]
    return markdown_table(head, rows)


def main(argv: list[str] | None = None) -> dict:
    parser = _parser()
    args = parser.parse_args(argv)
    fail_unwritable(parser, "--out", args.out, folder=False)
    print(
        f"driving {args.episodes} episodes for {args.steps} steps ({args.driver}, noisy, "
        f"{'64x48' if args.small_cameras else '160x120'})",
        file=sys.stderr,
        flush=True,
    )
    d = drive(args.episodes, args.steps, args.seed, args.driver, args.small_cameras)
    cam, n = d["camera"], d["rgb"].shape[0]
    import cv2

    pairs_of = [episode_pairs(d["actions"][i]) for i in range(n)]
    rate_batch = args.rate_batch or (4096 if jax.default_backend() == "gpu" else 64)
    results = []
    for kind in ("depth", "sift", "orb", None):
        name = {"depth": f"depth ICP ({jax.default_backend()})", None: "dead reckoning"}.get(kind, kind)
        results.append(_estimator_result(kind, name, d, pairs_of, args.threads, rate_batch, args.repeats))
        print(f"  {name}: {results[-1]['pairs']} pairs", file=sys.stderr, flush=True)
    table = _table(results, args.threads, rate_batch)
    machine = machine_info()
    print(
        f"\nmachine: {machine['processor']}, {machine['cpu_count']} cores; OpenCV {cv2.__version__}; "
        f"{n} tiny episodes driven by the {args.driver}, noisy, camera {cam.width}x{cam.height}"
    )
    print(table)
    payload = {"benchmark": "odometry", "driver": args.driver, "machine": machine, "results": results, "table": table}
    finish(args.out, payload)
    return payload


if __name__ == "__main__":
    main()
