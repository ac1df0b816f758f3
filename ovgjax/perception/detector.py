"""The goal detector (stands in for RedNet): per-frame detections with a miss
and a false-positive rate, and the consistency rule that confirms a place
after several detections of it. All jit + vmap-able.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.config import GOAL_CATEGORIES
from ovgjax.sim.render import CameraSpec, View


class Detection(NamedTuple):
    """Goal detector output: found bool[], goal point float32[2] (agent frame:
    x forward, y left, metres), mask area int32[] (pixels), false_positive
    bool[] the report is another object (the simulation's truth, kept for the
    evaluation's record; an agent must not read it)."""

    found: jax.Array
    point: jax.Array
    area: jax.Array
    false_positive: jax.Array


@dataclass(frozen=True)
class DetectorSpec:
    """The goal detector's settings (it stands in for RedNet).

    Attributes:
      max_range_m: mask pixels lie closer than this; min_area_px: pixels a
      mask needs in the front view (a panorama view needs the same share of
      its image); miss_rate: chance a visible goal is missed;
      false_positive_rate: chance a view without the goal reports another
      object instead; confirmations: detections of one place needed before
      the agent takes it for the goal (the reference code's consistency
      rule: 3); merge_m: a detection this close to an earlier one's place is
      the same place (the reference code: 1 m).
    """

    max_range_m: float = 3.0
    min_area_px: int = 20
    miss_rate: float = 0.0
    false_positive_rate: float = 0.0
    confirmations: int = 1
    merge_m: float = 1.0

    def __post_init__(self):
        if not 0.0 <= self.miss_rate <= 1.0 or not 0.0 <= self.false_positive_rate <= 1.0:
            raise ValueError(f"detector rates must lie in [0, 1], got {self.miss_rate}, {self.false_positive_rate}")
        if self.confirmations < 1 or self.max_range_m <= 0 or self.merge_m <= 0 or self.min_area_px < 1:
            raise ValueError(f"detector settings out of range: {self}")

    def frame_kw(self) -> dict:
        """The per-frame settings, as :func:`detect_goal` takes them."""
        return dict(
            max_range_m=self.max_range_m,
            min_area_px=self.min_area_px,
            miss_rate=self.miss_rate,
            false_positive_rate=self.false_positive_rate,
        )


# The evaluation's detectors. "perfect" sees every goal pixel within 3 m and
# nothing else: the upper bound. "realistic" (the default of ``ovgjax eval``)
# has the reference code's range (5 m) and consistency rule (3 detections of
# one place within 1 m) and per-frame errors: a visible goal missed in one
# frame of 5 and another object reported in one frame of 200 that lacks the
# goal. The rates are this project's choice, not a measurement of RedNet
# (no per-frame rate of it was found published); the false-positive rate is
# set so that false-detection stops are at most a quarter of random
# subgoals' failures on the calibrated mp3d-like world (1 in 50 made them
# 65% there; docs/design.md). Set others with ``--detector-miss`` /
# ``--detector-fp``.
DETECTORS = {
    "perfect": DetectorSpec(),
    "realistic": DetectorSpec(max_range_m=5.0, miss_rate=0.2, false_positive_rate=0.005, confirmations=3),
}


def detector_spec(name: str, miss_rate: float | None = None, false_positive_rate: float | None = None) -> DetectorSpec:
    """``DETECTORS[name]`` with the rates that are given (None: the named
    detector's own). Raises ValueError for a rate outside [0, 1]."""
    rates = {"miss_rate": miss_rate, "false_positive_rate": false_positive_rate}
    return dataclasses.replace(DETECTORS[name], **{k: v for k, v in rates.items() if v is not None})


# Places remembered by the consistency rule (the weakest is replaced).
SIGHTING_SLOTS = 4


class Sightings(NamedTuple):
    """Places the detector reported, for the consistency rule: xy
    float32[S, 2] (start frame) where the latest detection of each place
    pointed, count int32[S] detections of it (0: a free slot)."""

    xy: jax.Array
    count: jax.Array


def no_sightings() -> Sightings:
    return Sightings(jnp.zeros((SIGHTING_SLOTS, 2), jnp.float32), jnp.zeros(SIGHTING_SLOTS, jnp.int32))


def confirm(sightings: Sightings, found: jax.Array, xy: jax.Array, spec: DetectorSpec):
    """Count a detection (``found`` bool[], goal point ``xy`` float32[2],
    start frame) towards its place: the remembered place within
    ``spec.merge_m``, else a new one in the weakest slot. Returns
    ``(sightings, confirmed)``: confirmed is True where this detection brings
    its place to ``spec.confirmations`` or more (with 1, every detection)."""
    d = jnp.linalg.norm(sightings.xy - xy, axis=-1)
    same = (sightings.count > 0) & (d < spec.merge_m)
    j = jnp.where(same.any(), jnp.argmin(jnp.where(same, d, jnp.inf)), jnp.argmin(sightings.count))
    count = jnp.where(same.any(), sightings.count[j], 0) + 1
    new = Sightings(sightings.xy.at[j].set(xy), sightings.count.at[j].set(count))
    out = jax.tree_util.tree_map(lambda a, b: jnp.where(found, a, b), new, sightings)
    return out, found & (count >= spec.confirmations)


def forget(sightings: Sightings, xy: jax.Array, spec: DetectorSpec, when: jax.Array) -> Sightings:
    """Drop the places within ``spec.merge_m`` of ``xy`` where ``when`` (a last
    mile given up there): they need their confirmations again."""
    near = jnp.linalg.norm(sightings.xy - xy, axis=-1) < spec.merge_m
    return sightings._replace(count=jnp.where(when & near, 0, sightings.count))


def detect_goal(
    view: View,
    goal: jax.Array,
    camera: CameraSpec,
    key: jax.Array,
    max_range_m: float = DetectorSpec.max_range_m,
    min_area_px: int = DetectorSpec.min_area_px,
    miss_rate: float = DetectorSpec.miss_rate,
    false_positive_rate: float = DetectorSpec.false_positive_rate,
) -> Detection:
    """Find the goal category in the front view (stands in for RedNet).

    The mask is every pixel of class ``goal`` closer than ``max_range_m``; it
    counts when it has at least ``min_area_px`` pixels and survives the
    ``miss_rate``. With ``false_positive_rate``, a view without the goal
    reports the largest other object instead. The goal point lies at the
    median depth of the mask, along the bearing of the mask's median column.
    """
    k_miss, k_fp = jax.random.split(key)
    sem, depth = view.semantic, view.depth
    n_goal = len(GOAL_CATEGORIES)
    near = (depth > 0) & (depth <= max_range_m)
    true_mask = (sem == goal) & near
    true_found = (true_mask.sum() >= min_area_px) & (jax.random.uniform(k_miss) >= miss_rate)
    # The false positive: the most visible other goal-category object.
    counts = (
        jnp.zeros(n_goal)
        .at[jnp.clip(sem, 0, n_goal - 1)]
        .add(((sem >= 0) & (sem < n_goal) & (sem != goal) & near).astype(jnp.float32))
    )
    other = jnp.argmax(counts)
    fp_mask = (sem == other) & (sem != goal) & near  # none where no other object shows
    fp_found = ~true_found & (fp_mask.sum() >= min_area_px) & (jax.random.uniform(k_fp) < false_positive_rate)
    mask = jnp.where(true_found, true_mask, fp_mask)
    found = true_found | fp_found
    d = jnp.nanmedian(jnp.where(mask, depth, jnp.nan))
    col_weight = mask.sum(0)
    cum = jnp.cumsum(col_weight)
    median_col = jnp.argmax(cum >= 0.5 * cum[-1]).astype(jnp.float32) + 0.5
    y = -(median_col - 0.5 * camera.width) / camera.focal_px * d
    point = jnp.where(found, jnp.stack([d, y]), 0.0)
    return Detection(found, jnp.nan_to_num(point), mask.sum().astype(jnp.int32), fp_found)
