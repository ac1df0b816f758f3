"""Evaluation: the one batched rollout and the ObjectNav metrics."""

from ovgjax.eval.metrics import EpisodeMetrics, episode_metrics, field_at, mean_ci
from ovgjax.eval.rollout import RolloutOutput, make_rollout

__all__ = ["EpisodeMetrics", "RolloutOutput", "episode_metrics", "field_at", "make_rollout", "mean_ci"]
