"""Score per-episode results as the paper does.

:func:`summarise` turns the results of :func:`ovgjax.eval.run.run_episodes`
into SR, SPL and DTS with 95% confidence intervals, overall, per goal
category and per start-to-goal distance bin, with each failed episode's
cause and the online ranking of an OVG agent's decisions;
:func:`paired_differences` compares agents episode by episode.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ovgjax.config import EPISODE, GOAL_CATEGORIES
from ovgjax.eval.metrics import episode_metrics, mcnemar_exact, mean_ci, paired_bootstrap

DISTANCE_BINS = EPISODE.distance_bins


def summarise(results: dict[str, np.ndarray]) -> dict[str, Any]:
    """SR, SPL, DTS (mean and 95% CI half-width) overall, per category, per distance bin."""
    m = episode_metrics(results["called_stop"], results["final_dist_m"], results["shortest_m"], results["travelled_m"])
    dts = np.where(np.isfinite(m.dts_m), m.dts_m, np.nan)

    def block(mask: np.ndarray) -> dict[str, Any]:
        return {
            "episodes": int(mask.sum()),
            "sr": mean_ci(m.success[mask].astype(float)),
            "spl": mean_ci(m.spl[mask]),
            "dts_m": mean_ci(dts[mask]),
        }

    every = np.ones(len(m.success), bool)
    out = {
        "overall": block(every),
        "per_category": {},
        "per_distance": {},
        "success": m.success.tolist(),
        "spl": m.spl.tolist(),
    }
    out["episode_stats"] = episode_stats(results)
    bins = {label: (results["shortest_m"] >= lo) & (results["shortest_m"] < hi) for lo, hi, label in DISTANCE_BINS}
    bins = {label: mask for label, mask in bins.items() if mask.any()}
    if "sightings" in results:
        causes = failure_causes(results, m.success)
        out["failure_cause"] = causes

        def tally(mask: np.ndarray) -> dict[str, int]:
            picked = [c for c, keep in zip(causes, mask) if keep and c is not None]
            return {c: picked.count(c) for c in FAILURE_CAUSES}

        out["failures"] = {"overall": tally(every), **{label: tally(mask) for label, mask in bins.items()}}
    if "online" in results:
        out["online"] = online_summary(results["online"])
    if "online_targets" in results:
        out["online_targets"] = online_summary(results["online_targets"])
    for g, name in enumerate(GOAL_CATEGORIES):
        mask = results["goal"] == g
        if mask.any():
            out["per_category"][name] = block(mask)
    for label, mask in bins.items():
        out["per_distance"][label] = block(mask)
    return out


# Why an OVG agent's episode failed, decided from its own record in this order.
FAILURE_CAUSES = (
    "stopped at a false detection",  # called stop at the goal point of a detector false positive
    "stopped outside the region",  # called stop at a true detection's goal point, outside the region
    "boxed in",  # called stop with no candidate and no visited node to go back to
    "graph full",  # out of steps with nodes dropped (OVG overflow)
    "stuck",  # out of steps without moving PROGRESS_M in the last STUCK_STEPS steps
    "never saw the goal",  # out of steps with no last mile begun
    "last mile failed",  # out of steps after a last mile was given up
    "out of steps",  # out of steps otherwise (in a last mile at the end)
)
STUCK_STEPS = 60


def failure_causes(results: dict[str, np.ndarray], success: np.ndarray) -> list[str | None]:
    """One cause per episode (``FAILURE_CAUSES``; None where it succeeded),
    from what an OVG agent keeps (:func:`keep_ovg_agent`)."""
    out = []
    for e, ok in enumerate(np.asarray(success, bool)):
        if ok:
            out.append(None)
        elif results["called_stop"][e]:
            if results["boxed"][e]:
                out.append("boxed in")
            elif results["goal_false"][e]:
                out.append("stopped at a false detection")
            else:
                out.append("stopped outside the region")
        elif results["overflow"][e] > 0:
            out.append("graph full")
        elif results["still"][e] >= STUCK_STEPS:
            out.append("stuck")
        elif results["sightings"][e] == 0:
            out.append("never saw the goal")
        elif results["lm_failures"][e] > 0:
            out.append("last mile failed")
        else:
            out.append("out of steps")
    return out


def episode_stats(results: dict[str, np.ndarray]) -> dict[str, float]:
    """Per-episode bookkeeping: timeouts, and for OVG agents decisions, final
    node count, overflowing graphs and target changes between decisions."""
    if len(results["called_stop"]) == 0:
        return {}
    stats = {"timeout_share": float(np.mean(~np.asarray(results["called_stop"], bool)))}
    if "decisions" in results:
        d, nodes = np.asarray(results["decisions"], float), np.asarray(results["nodes"], float)
        stats.update(
            decisions_mean=float(d.mean()),
            nodes_mean=float(nodes.mean()),
            nodes_max=int(nodes.max()),
            overflow_share=float(np.mean(np.asarray(results["overflow"]) > 0)),
            target_changes_per_decision=float(np.asarray(results["changes"]).sum() / max(d.sum(), 1)),
        )
    return stats


def online_summary(online: np.ndarray) -> dict[str, dict[str, float]]:
    """Online NRS / ESA / MDT of the value function and of each rule, pooled
    over every scored decision of the episodes (``online`` float[E, 1 + R, F],
    ``ovgjax.nav.ovgnav.ONLINE_FIELDS``)."""
    from ovgjax.nav.ovgnav import ONLINE_FIELDS
    from ovgjax.ovg.ranking import RULES

    total = np.asarray(online, np.float64).sum(0)
    col = {f: i for i, f in enumerate(ONLINE_FIELDS)}
    out = {}
    for i, name in enumerate(("agent", *RULES)):
        n = total[i, col["decisions"]]
        out[name] = {
            "decisions": int(n),
            "nrs": float(total[i, col["nrs"]] / max(n, 1)),
            "mdt_m": float(total[i, col["mdt_m"]] / max(n, 1)),
            "esa": float(total[i, col["esa_correct"]] / max(total[i, col["esa_pairs"]], 1)),
            "esa_ref": float(total[i, col["esa_ref"]] / max(total[i, col["edge_graphs"]], 1)),
            "mdt_ref_m": float(total[i, col["mdt_ref_m"]] / max(n, 1)),
        }
    return out


def paired_differences(summaries: dict[str, dict[str, Any]], reference: str | None = None) -> dict[str, dict[str, Any]]:
    """Each agent minus ``reference`` (default: the first agent), episode by
    episode: mean and 95% CI half-width of the per-episode differences in
    success and SPL, the exact McNemar test of success (``mcnemar``: the
    episodes won and lost against the reference, two-sided p) and a paired
    bootstrap 95% interval of the SPL difference (``spl_bootstrap``: mean,
    lower, upper).

    Every agent runs the same episodes in the same order, so the
    differences are paired: far tighter than comparing two agents'
    intervals. An agent cut short is compared on the episodes both finished.
    """
    names = list(summaries)
    if len(names) < 2:
        return {}
    reference = names[0] if reference is None else reference
    ref = summaries[reference]
    out = {}
    for name in names:
        if name == reference:
            continue
        n = min(len(ref["success"]), len(summaries[name]["success"]))
        diff = {
            m: np.asarray(summaries[name][m][:n], float) - np.asarray(ref[m][:n], float) for m in ("success", "spl")
        }
        won, lost, p = mcnemar_exact(summaries[name]["success"][:n], ref["success"][:n])
        out[name] = {
            "episodes": n,
            "sr": mean_ci(diff["success"]),
            "spl": mean_ci(diff["spl"]),
            "mcnemar": {"won": won, "lost": lost, "p": p},
            "spl_bootstrap": paired_bootstrap(summaries[name]["spl"][:n], ref["spl"][:n]),
        }
    return out


def paired_comparisons(summaries: dict[str, dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """:func:`paired_differences` against the first agent and against random
    subgoals (the gain that carries over between houses), keyed by the
    reference; empty with one agent."""
    if len(summaries) < 2:
        return {}
    first = next(iter(summaries))
    references = [first] + [n for n in summaries if n.startswith("random") and n != first][:1]
    return {ref: paired_differences(summaries, ref) for ref in references}
