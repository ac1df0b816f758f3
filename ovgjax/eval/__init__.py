"""Evaluation: episode sets run through the rollout, scored with the ObjectNav metrics."""

from ovgjax.eval.evaluate import (
    episode_stats,
    keep_ovg_agent,
    markdown_report,
    online_summary,
    paired_comparisons,
    paired_differences,
    run_episodes,
    summarise,
)
from ovgjax.eval.metrics import (
    EpisodeMetrics,
    episode_metrics,
    field_at,
    mcnemar_exact,
    mean_ci,
    paired_bootstrap,
)

__all__ = [
    "EpisodeMetrics",
    "episode_metrics",
    "episode_stats",
    "field_at",
    "keep_ovg_agent",
    "markdown_report",
    "mcnemar_exact",
    "mean_ci",
    "online_summary",
    "paired_bootstrap",
    "paired_comparisons",
    "paired_differences",
    "run_episodes",
    "summarise",
]
