"""Evaluation: episode sets run through the rollout (``run``), scored with the
ObjectNav metrics (``metrics``, ``stats``) and reported as the paper's tables (``report``)."""

from ovgjax.eval.evaluation import EvalConfig, evaluate, select_episodes
from ovgjax.eval.metrics import (
    EpisodeMetrics,
    episode_metrics,
    field_at,
    mcnemar_exact,
    mean_ci,
    paired_bootstrap,
)
from ovgjax.eval.report import markdown_report, paper_tables
from ovgjax.eval.run import keep_ovg_agent, run_episodes
from ovgjax.eval.stats import (
    FAILURE_CAUSES,
    episode_stats,
    failure_causes,
    online_summary,
    paired_comparisons,
    paired_differences,
    summarise,
)

__all__ = [
    "EvalConfig",
    "FAILURE_CAUSES",
    "EpisodeMetrics",
    "episode_metrics",
    "episode_stats",
    "evaluate",
    "failure_causes",
    "field_at",
    "keep_ovg_agent",
    "markdown_report",
    "mcnemar_exact",
    "mean_ci",
    "online_summary",
    "paired_bootstrap",
    "paired_comparisons",
    "paired_differences",
    "paper_tables",
    "run_episodes",
    "select_episodes",
    "summarise",
]
