"""The numbers OVG-Nav fixes, in one place.

Every constant of the method (the paper's numbers; docs/design.md) lives here; kernels, tests and
experiments read them from this module and never repeat a literal. Each group
is a frozen dataclass so it can be closed over by ``make_*`` factories (static
configuration); values that a sweep varies are passed to jitted code as arrays
instead.

Units are in the field names or docstrings: metres (``_m``), degrees
(``_deg``), radians (``_rad``), seconds (``_s``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

# Habitat MP3D ObjectNav goal categories, in their id order 0-20.
GOAL_CATEGORIES: tuple[str, ...] = (
    "chair",
    "table",
    "picture",
    "cabinet",
    "cushion",
    "sofa",
    "bed",
    "chest_of_drawers",
    "plant",
    "sink",
    "toilet",
    "stool",
    "towel",
    "tv_monitor",
    "shower",
    "bathtub",
    "counter",
    "fireplace",
    "gym_equipment",
    "seating",
    "clothes",
)
NUM_GOAL_CATEGORIES: int = len(GOAL_CATEGORIES)
# Success regions (``ovgjax.scene.geodesic``): the cells near a goal instance
# that see it (ObjectNav's view points), or every navigable cell near it.
SUCCESS_RULES: tuple[str, ...] = ("view-points", "distance")
# Decision slots of a gated rollout (``ovgjax.rollout.make_rollout``), as a
# share of the batch: the panorama, the OVG update and the values run for at
# most this many environments a step. Not the paper's: a throughput setting
# (docs/design.md gives the waits it causes).
DECIDE_SHARE: float = 0.25


@dataclass(frozen=True)
class Actions:
    """Discrete action space (Habitat ObjectNav ids).

    Attributes:
      stop, move_forward, turn_left, turn_right: action ids (int).
      forward_m: translation of ``move_forward`` in metres.
      turn_deg: rotation of a turn in degrees; ``turn_left`` is
        counter-clockwise (+heading), ``turn_right`` clockwise.
    """

    stop: int = 0
    move_forward: int = 1
    turn_left: int = 2
    turn_right: int = 3
    forward_m: float = 0.25
    turn_deg: float = 30.0

    @property
    def num_actions(self) -> int:
        return 4

    @property
    def turn_rad(self) -> float:
        return math.radians(self.turn_deg)

    @property
    def turns_per_circle(self) -> int:
        """Turns that bring the agent back to its heading (12 of 30 degrees)."""
        return round(360.0 / self.turn_deg)


@dataclass(frozen=True)
class Agent:
    """The mobile base (a cylinder) and where its cameras sit, in metres."""

    radius_m: float = 0.18
    height_m: float = 0.88
    camera_height_m: float = 0.88


@dataclass(frozen=True)
class Camera:
    """Front RGB-D camera.

    Habitat renders 640x480; ovgjax defaults to a smaller image (configurable)
    so that thousands of cameras ray-cast at once.
    """

    hfov_deg: float = 79.0
    min_depth_m: float = 0.5
    max_depth_m: float = 5.0
    width: int = 160
    height: int = 120
    habitat_width: int = 640
    habitat_height: int = 480


@dataclass(frozen=True)
class Panorama:
    """360-degree RGB camera, split into ``num_views`` views of ``view_deg``."""

    num_views: int = 12
    view_deg: float = 30.0


@dataclass(frozen=True)
class ObjectValue:
    """v(n) = max(1 - d_geo(n, goal) / d_max_m, 0), d_geo read at the
    navigable cell nearest to n within snap_m."""

    d_max_m: float = 30.0
    snap_m: float = 0.5


@dataclass(frozen=True)
class LossWeights:
    """Loss = alpha * L2(v_hat, v) + beta * L_adj."""

    alpha: float = 1.0
    beta: float = 100.0


@dataclass(frozen=True)
class Training:
    """Training schedule of the reference code.

    Adam with weight decay; the learning rate is multiplied by
    ``lr_decay`` at each fraction of the run in ``lr_decay_at``.
    """

    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    epochs: int = 6
    lr_decay: float = 0.1
    lr_decay_at: tuple[float, ...] = (1.0 / 3.0, 2.0 / 3.0)
    batch_size: int = 512


@dataclass(frozen=True)
class PaperDataset:
    """Size of the paper's OVG data set (MP3D)."""

    num_snapshots: int = 343_294
    num_train_scenes: int = 56
    num_val_scenes: int = 11


@dataclass(frozen=True)
class Episode:
    """ObjectNav episode limits."""

    max_steps: int = 500
    success_distance_m: float = 1.0
    # Which cells near a goal instance count (SUCCESS_RULES): "view-points",
    # those from which it is visible (ObjectNav), or "distance", all of them.
    success_rule: str = "view-points"
    # Habitat's implementation of success: geodesic distance to the goal's
    # view points at most this.
    habitat_view_point_distance_m: float = 0.1
    # Start-to-goal geodesic distance bins of the reports and of
    # `ovgjax eval --stratify`: (low m, high m, label), low inclusive.
    distance_bins: tuple[tuple[float, float, str], ...] = (
        (0.0, 5.0, "< 5 m"),
        (5.0, 10.0, "5-10 m"),
        (10.0, float("inf"), ">= 10 m"),
    )


@dataclass(frozen=True)
class MotionNoise:
    """Truncated-Gaussian noise of one action type (LoCoBot ILQR model).

    Attributes:
      trans_mean_m: mean of |noise| along (forward, lateral), metres.
      trans_var_m2: variance along (forward, lateral), m^2 (sigma = sqrt).
      rot_mean_rad: mean of |rotation noise|, radians.
      rot_var_rad2: variance of rotation noise, rad^2.
    """

    trans_mean_m: tuple[float, float]
    trans_var_m2: tuple[float, float]
    rot_mean_rad: float
    rot_var_rad2: float


@dataclass(frozen=True)
class ActuationNoise:
    """LoCoBot ILQR actuation noise.

    Samples are truncated at ``truncate_sigma`` standard deviations; the
    translation noise never cancels more than ``max_cancel`` of the commanded
    amount, and noise takes the sign of the command. ``multiplier`` scales the
    noise (0 = off); sweeps pass it as a traced array.
    """

    forward: MotionNoise = field(
        default_factory=lambda: MotionNoise(
            trans_mean_m=(0.014, 0.009),
            trans_var_m2=(0.006, 0.005),
            rot_mean_rad=0.008,
            rot_var_rad2=0.004,
        )
    )
    turn: MotionNoise = field(
        default_factory=lambda: MotionNoise(
            trans_mean_m=(0.003, 0.003),
            trans_var_m2=(0.002, 0.003),
            rot_mean_rad=0.023,
            rot_var_rad2=0.012,
        )
    )
    truncate_sigma: float = 3.0
    max_cancel: float = 0.95
    multiplier: float = 1.0


@dataclass(frozen=True)
class DepthNoise:
    """Redwood-style depth noise.

    Pixel jitter ``jitter_px * k * N(0, 1)``; disparity noise
    ``d' = baseline_focal * quant / round((baseline_focal / d +
    disparity_sigma * k * N(0, 1)) * quant)``; depths at or beyond
    ``max_valid_m`` read 0. ``k`` is the multiplier (0 = off).
    """

    jitter_px: float = 0.25
    baseline_focal: float = 35.130
    quantisation: float = 8.0
    disparity_sigma: float = 0.027778
    max_valid_m: float = 10.0
    multiplier: float = 1.0


@dataclass(frozen=True)
class DepthOdometry:
    """Depth odometry on the device (``ovgjax.nav.depth_odometry``).

    Frame pairs are aligned in the plane (forward, left, yaw) by
    point-to-plane ICP with projective association, coarse to fine: at each
    ``(scale, gates_m)`` of ``levels`` the depth is averaged over
    ``scale x scale`` blocks and one Gauss-Newton iteration runs per gate
    (a correspondence counts when its points lie nearer than the gate).
    Before the first level, ``search_count`` headings spread over
    ``search_sigmas`` standard deviations of the action's yaw noise are
    scored at ``search_scale`` (residuals truncated at ``search_truncate_m``)
    and the best one starts ICP.

    A point's residual has the standard deviation ``sigma_m + sigma_per_m2 *
    depth**2`` (the Redwood model's quantisation grows with depth squared),
    Huber-weighted beyond ``huber_sigmas`` of it; neighbouring points share
    their noise, so each counts ``point_weight`` of one independent reading.
    The action's nominal motion with the actuation noise's variance is the
    prior, which fixes what the depth cannot see (sliding along a flat wall).
    A pair falls back to the nominal motion when fewer than ``min_points``
    correspondences remain, or the estimate lies beyond ``gate_sigmas``
    standard deviations of it (forward: only above, since a blocked move
    travels less). A point's normal comes from its four neighbours, and only
    where their depths differ by less than ``edge_m + edge_per_m * depth``
    (not across an object's edge).
    """

    levels: tuple[tuple[int, tuple[float, ...]], ...] = ((4, (0.4, 0.3, 0.2, 0.15)), (2, (0.15, 0.1, 0.08, 0.08)))
    search_scale: int = 4
    search_count: int = 17
    search_sigmas: float = 3.0
    search_truncate_m: float = 0.1
    sigma_m: float = 0.01
    sigma_per_m2: float = 0.003
    huber_sigmas: float = 2.0
    point_weight: float = 0.1
    min_points: int = 30
    gate_sigmas: float = 3.2
    edge_m: float = 0.05
    edge_per_m: float = 0.1


@dataclass(frozen=True)
class Grid:
    """Rasterisation of scenes and local maps."""

    cell_size_m: float = 0.05


@dataclass(frozen=True)
class PaperResults:
    """Published numbers to compare orderings with (MP3D val).

    Table I: (SR, SPL, DTS_m). Table III: (SR, SPL). Table II: (NRS, ESA).
    """

    ovgnav_clean: tuple[float, float, float] = (0.358, 0.123, 5.69)
    ovgnav_noisy: tuple[float, float, float] = (0.278, 0.081, 6.40)
    ablation_random: tuple[float, float] = (0.197, 0.053)
    ablation_random_dts_m: float = 6.54
    ablation_commonsense_only: tuple[float, float] = (0.259, 0.074)
    ablation_visual_only: tuple[float, float] = (0.345, 0.116)
    ablation_both: tuple[float, float] = (0.358, 0.123)
    ovgnet_without_commonsense: tuple[float, float] = (0.909, 0.675)
    ovgnet_with_commonsense: tuple[float, float] = (0.912, 0.695)


ACTIONS = Actions()
AGENT = Agent()
CAMERA = Camera()
PANORAMA = Panorama()
OBJECT_VALUE = ObjectValue()
LOSS = LossWeights()
TRAINING = Training()
PAPER_DATASET = PaperDataset()
EPISODE = Episode()
ACTUATION_NOISE = ActuationNoise()
DEPTH_NOISE = DepthNoise()
DEPTH_ODOMETRY = DepthOdometry()
GRID = Grid()
PAPER_RESULTS = PaperResults()
