"""Visual odometry: the agent's pose from its front RGB-D camera alone.

Between consecutive front frames, keypoints (SIFT by default, for its
sub-pixel positions; ORB as an option) are matched (Lowe's ratio test); the
previous frame's matched keypoints are lifted to 3-D with its depth
(readings clipped at the range's ends are skipped), and
``cv2.solvePnPRansac`` (AP3P minimal sets, refined with Levenberg-Marquardt
on the inliers) finds the camera motion that projects them onto the current
frame's keypoints. The planar part of
that motion (forward, left, yaw) is accumulated from the start pose. When a
pair gives too few inliers (a blank wall, a view too close to see) or a
motion no single action can make, the step falls
back to the nominal motion of the action taken (dead reckoning), and the
fallback is counted.

It runs on the host (OpenCV): one ``jax.pure_callback`` per rollout step
handles the whole batch, its frame pairs spread over threads, so the rest of
the loop stays one batched program.
The time spent in it is accumulated in the returned ``stats``.

``make_odometry`` picks an estimator by name: ``depth`` (the default; ICP of
the depth frames on the device, ``ovgjax.nav.depth_odometry``), or these
keypoint estimators, ``sift`` and ``orb``, kept as its reference.
"""

from __future__ import annotations

import hashlib
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.config import ACTIONS
from ovgjax.geometry import rotate
from ovgjax.rollout.base import PoseEstimator
from ovgjax.sim.render import CameraSpec

MIN_INLIERS = 8
ODOMETRY_KINDS = ("depth", "sift", "orb")
RATIO = 0.8  # Lowe's ratio for a keypoint match


def _digest(frame: np.ndarray) -> bytes:
    return hashlib.blake2b(np.ascontiguousarray(frame).tobytes(), digest_size=16).digest()


def _nominal(action: int) -> np.ndarray:
    if action == ACTIONS.move_forward:
        return np.array([ACTIONS.forward_m, 0.0, 0.0])
    if action == ACTIONS.turn_left:
        return np.array([0.0, 0.0, ACTIONS.turn_rad])
    if action == ACTIONS.turn_right:
        return np.array([0.0, 0.0, -ACTIONS.turn_rad])
    return np.zeros(3)


class _Keypoints:
    """Keypoint detection and PnP for one camera (OpenCV objects built once)."""

    def __init__(self, camera: CameraSpec, kind: str = "sift"):
        import cv2

        self.cv2 = cv2
        if kind == "orb":
            small = min(camera.width, camera.height)
            patch = int(max(7, min(31, small // 4)))
            self.features = cv2.ORB_create(
                nfeatures=500, scaleFactor=1.2, nlevels=4, edgeThreshold=patch, patchSize=patch, fastThreshold=10
            )
            self.matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        elif kind == "sift":
            self.features = cv2.SIFT_create(nfeatures=500, contrastThreshold=0.02)
            self.matcher = cv2.BFMatcher(cv2.NORM_L2)
        else:
            raise ValueError(f"keypoints must be 'orb' or 'sift', got {kind!r}")
        self.camera = camera
        f = camera.focal_px
        # OpenCV puts pixel centres at integers; the renderer at half-integers.
        self.k = np.array([[f, 0.0, 0.5 * camera.width - 0.5], [0.0, f, 0.5 * camera.height - 0.5], [0, 0, 1]])

    def detect(self, rgb) -> tuple:
        """(keypoints, descriptors) of an RGB frame."""
        return self.features.detectAndCompute(self.cv2.cvtColor(rgb, self.cv2.COLOR_RGB2GRAY), None)

    def relative(self, feats0, depth0, feats1) -> tuple[np.ndarray, int]:
        """(forward, left, yaw) of frame 1's camera in frame 0's, and the inlier
        count, from the frames' ``detect`` results and frame 0's depth."""
        cv2 = self.cv2
        (kp0, d0), (kp1, d1) = feats0, feats1
        if d0 is None or d1 is None or len(kp0) < MIN_INLIERS or len(kp1) < MIN_INLIERS:
            return np.zeros(3), 0
        # Lowe's ratio test: the procedural textures repeat, and ambiguous
        # matches would make RANSAC run its whole budget.
        matches = [
            a[0] for a in self.matcher.knnMatch(d0, d1, k=2) if len(a) == 2 and a[0].distance < RATIO * a[1].distance
        ]
        obj, img = [], []
        h, w = depth0.shape
        for m in matches:
            u, v = kp0[m.queryIdx].pt
            z = depth0[min(h - 1, int(round(v))), min(w - 1, int(round(u)))]
            # Readings at the range's ends are clipped, not measured.
            if not self.camera.measured(z):
                continue
            obj.append([(u - self.k[0, 2]) * z / self.k[0, 0], (v - self.k[1, 2]) * z / self.k[1, 1], z])
            img.append(kp1[m.trainIdx].pt)
        if len(obj) < MIN_INLIERS:
            return np.zeros(3), 0
        obj, img = np.array(obj, np.float64), np.array(img, np.float64)
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            obj,
            img,
            self.k,
            None,
            iterationsCount=500,
            reprojectionError=1.5,
            confidence=0.999,
            flags=cv2.SOLVEPNP_AP3P,
        )
        if not ok or inliers is None or len(inliers) < MIN_INLIERS:
            return np.zeros(3), 0
        inl = inliers.reshape(-1)
        rvec, tvec = cv2.solvePnPRefineLM(obj[inl], img[inl], self.k, None, rvec, tvec)
        rot, _ = cv2.Rodrigues(rvec)
        # X1 = R X0 + t: camera 1 sits at -R^T t in camera 0's frame (x right, y down, z forward).
        p = -rot.T @ tvec.reshape(3)
        fwd = rot.T @ np.array([0.0, 0.0, 1.0])
        rel = np.array([p[2], -p[0], math.atan2(-fwd[0], fwd[2])])
        # One action moves at most a forward step or turns a turn: larger is a wrong fit.
        if np.hypot(rel[0], rel[1]) > 1.6 * ACTIONS.forward_m or abs(rel[2]) > 1.5 * ACTIONS.turn_rad:
            return np.zeros(3), 0
        return rel, int(len(inliers))


def make_visual_odometry(
    camera: CameraSpec, keypoints: str = "sift", threads: int | None = None
) -> tuple[PoseEstimator, dict]:
    """(estimator for ``make_rollout``, stats dict: calls, frames, fallbacks, seconds).

    Args:
      keypoints: ``"sift"`` (sub-pixel keypoints; the default) or ``"orb"``.
      threads: host threads over the batch's frame pairs (OpenCV releases the
        GIL); default: every core. Each thread has its own detector, and
        each pair's result does not depend on the thread count.
    """
    import os
    import threading
    from concurrent.futures import ThreadPoolExecutor

    stats = {"calls": 0, "frames": 0, "fallbacks": 0, "seconds": 0.0, "threads": threads or os.cpu_count() or 1}
    local = threading.local()
    pool = None
    # Environment i's current frame is its previous frame at the next step:
    # its keypoints are kept, keyed by the frame's digest (a memo, so a new
    # episode in slot i simply misses).
    last_feats: dict[int, tuple[bytes, tuple]] = {}

    def pair(i, rgb0, depth0, rgb1):
        if not hasattr(local, "kp"):
            local.kp = _Keypoints(camera, keypoints)
        kp = local.kp
        hit = last_feats.get(i)
        feats0 = hit[1] if hit is not None and hit[0] == _digest(rgb0) else kp.detect(rgb0)
        feats1 = kp.detect(rgb1)
        last_feats[i] = (_digest(rgb1), feats1)
        return kp.relative(feats0, depth0, feats1)

    def host(rgb0, depth0, rgb1, last):
        nonlocal pool
        t0 = time.perf_counter()
        if pool is None:
            if stats["threads"] > 1:
                import cv2

                cv2.setNumThreads(1)  # parallel over pairs, not inside one
            pool = ThreadPoolExecutor(stats["threads"])
        rgb0, depth0, rgb1, last = (np.asarray(x) for x in (rgb0, depth0, rgb1, last))
        moving = [i for i in range(rgb0.shape[0]) if int(last[i]) != ACTIONS.stop]
        results = pool.map(lambda i: pair(i, rgb0[i], depth0[i], rgb1[i]), moving)
        out = np.zeros((rgb0.shape[0], 3), np.float32)
        for i, (rel, inliers) in zip(moving, results):
            if inliers < MIN_INLIERS:
                rel = _nominal(int(last[i]))
                stats["fallbacks"] += 1
            out[i] = rel
        stats["frames"] += len(moving)
        stats["calls"] += 1
        stats["seconds"] += time.perf_counter() - t0
        return out

    def init(starts, obs):
        return (obs.front.rgb, obs.front.depth, starts)

    def update(estate, obs, last):
        rgb0, depth0, pose = estate
        b = pose.shape[0]
        rel = jax.pure_callback(host, jax.ShapeDtypeStruct((b, 3), jnp.float32), rgb0, depth0, obs.front.rgb, last)
        new = jnp.concatenate([pose[:, :2] + rotate(rel[:, :2], pose[:, 2]), pose[:, 2:] + rel[:, 2:]], -1)
        return (obs.front.rgb, obs.front.depth, new), new

    return PoseEstimator(init, update), stats


def make_odometry(kind: str, camera: CameraSpec, threads: int | None = None) -> tuple[PoseEstimator, dict | None]:
    """(estimator, host stats or None) of one of ``ODOMETRY_KINDS``: ``depth``
    runs on the device and counts its fallbacks itself
    (``PoseEstimator.counts``); ``sift`` and ``orb`` are host estimators
    (``make_visual_odometry``, on ``threads`` threads)."""
    if kind == "depth":
        from ovgjax.nav.depth_odometry import make_depth_odometry

        return make_depth_odometry(camera), None
    if kind not in ODOMETRY_KINDS:
        raise ValueError(f"odometry must be one of {', '.join(ODOMETRY_KINDS)}, got {kind!r}")
    return make_visual_odometry(camera, kind, threads)
