"""Run an episode set through the rollout and score it as the paper does.

:func:`run_episodes` feeds batches of episodes (fixed batch shape: one
compile) to the project's one rollout with any policy; :func:`summarise`
turns the per-episode results into SR, SPL and DTS with 95% confidence
intervals, overall, per goal category and per start-to-goal distance bin;
:func:`markdown_report` prints them shaped like the paper's Tables I and III,
with :func:`paired_differences` against the first agent.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from ovgjax.benchmark import markdown_table
from ovgjax.config import EPISODE, GOAL_CATEGORIES, PAPER_RESULTS
from ovgjax.eval.metrics import episode_metrics, field_at, mcnemar_exact, mean_ci, paired_bootstrap
from ovgjax.nav.ovgnav import PROGRESS_M
from ovgjax.rollout import field_shape, make_rollout, run_batches
from ovgjax.scene.episodes import Episode, PreparedHouse
from ovgjax.sim.env import SimConfig, make_sim

DISTANCE_BINS = EPISODE.distance_bins


def run_episodes(
    episodes: list[Episode],
    houses: dict[int, PreparedHouse],
    cfg: SimConfig,
    make_policy: Callable[[Any], Any],
    make_inputs: Callable[[list[Episode], Any, Any], Any],
    max_steps: int,
    batch: int,
    noise: float = 0.0,
    seed: int = 0,
    pose_estimator=None,
    keep: Callable[[Any], dict] | None = None,
    trace=None,
    progress=None,
    shape: tuple[int, int] | None = None,
    each_batch: Callable[[dict[str, np.ndarray]], None] | None = None,
    decide_share: float | None = None,
) -> dict[str, np.ndarray]:
    """Per-episode results of ``episodes`` run with one policy.

    Args:
      make_policy: ``transform -> Policy`` (the grid transform of the fields);
      make_inputs: ``(episodes, starts, fields, rows) -> policy inputs`` of a
        batch, ``rows`` int[B] the batch's indices into ``episodes`` (the
        padding repeats the last);
      noise: actuation and depth noise multiplier (0 = clean);
      pose_estimator: passed to the rollout (None = ground-truth pose);
      keep: ``RolloutOutput -> {name: array[B, ...]}`` extra per-episode
        outputs to keep (trajectories for pictures and recordings);
      trace: passed to the rollout (per-step records for ``keep`` to read);
      shape: the geodesic-field shape of every batch (default: all of
        ``episodes``' houses), so that one compile serves every batch;
      each_batch: called after every batch with the results of the episodes
        run so far (the same dict as the return value, for a prefix);
      decide_share: run the policy gated (``make_rollout``; None: ungated).

    Returns:
      dict of arrays over episodes: called_stop, final_dist_m, shortest_m,
      travelled_m, stop_step, waits (steps spent waiting for a decision
      slot), goal, odometry_moves and odometry_fallbacks (frame pairs the
      pose estimator estimated, and fell back on, where it counts them),
      plus what ``keep`` returns.
    """
    sim = make_sim(cfg)
    t = houses[episodes[0].house_seed].grids.transform
    run = make_rollout(
        sim, make_policy(t), max_steps, pose_estimator=pose_estimator, trace=trace, decide_share=decide_share
    )
    shape = shape or field_shape(episodes, houses)
    dist_at = jax.jit(jax.vmap(lambda f, xy: field_at(f, xy, t.origin_xy, t.cell_size_m)))
    parts: list[dict[str, np.ndarray]] = []
    for part in run_batches(run, episodes, houses, cfg, make_inputs, batch, shape, noise=noise, seed=seed):
        out, n = part.out, part.count
        res = {
            "called_stop": out.stopped,
            "final_dist_m": dist_at(part.fields, out.final.pose[:, :2]),
            "travelled_m": out.travelled_m,
            "stop_step": out.stop_step,
            "waits": out.waits,
        }
        if out.odometry is not None:
            res["odometry_moves"], res["odometry_fallbacks"] = out.odometry
        if keep is not None:
            res.update(keep(out))
        parts.append({name: np.asarray(v)[:n] for name, v in res.items()})
        if progress:
            progress(part.start + n, len(episodes))
        if each_batch is not None and part.start + n < len(episodes):
            each_batch(_merge(parts, episodes))
    merged = _merge(parts, episodes)
    if each_batch is not None:
        each_batch(merged)  # the last batch's call: the results themselves, merged once
    return merged


def _merge(parts: list[dict[str, np.ndarray]], episodes: list[Episode]) -> dict[str, np.ndarray]:
    merged = {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}
    done = episodes[: len(merged["called_stop"])]
    merged["shortest_m"] = np.array([e.geodesic_distance_m for e in done], np.float32)
    merged["goal"] = np.array([e.goal_category for e in done], np.int32)
    return merged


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
    for g, name in enumerate(GOAL_CATEGORIES):
        mask = results["goal"] == g
        if mask.any():
            out["per_category"][name] = block(mask)
    for label, mask in bins.items():
        out["per_distance"][label] = block(mask)
    return out


def keep_ovg_agent(out) -> dict[str, Any]:
    """What an OVG agent's episodes keep beyond the metrics: the online
    scores of its decisions and its graph's bookkeeping (``NavState``)."""
    ps = out.policy_state
    return {
        "online": ps.online,
        "decisions": ps.decisions,
        "nodes": ps.ovg.count,
        "overflow": ps.ovg.overflow,
        "changes": ps.changes,
        "sightings": ps.sightings,
        "lm_failures": ps.lm_failures,
        "boxed": ps.boxed,
        "goal_false": ps.goal_false,
        "still": ps.still,
    }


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


def online_table(summaries: dict[str, dict[str, Any]]) -> str:
    """Online NRS of each OVG agent's own decisions, beside the feature-free
    rules' on the same decisions; empty without OVG agents."""
    from ovgjax.ovg.ranking import RULES

    rows = []
    for name, s in summaries.items():
        if "online" not in s:
            continue
        o, e = s["online"], s["episode_stats"]
        best = max(RULES, key=lambda r: o[r]["nrs"])
        rows.append(
            [
                name,
                o["agent"]["decisions"],
                f"{o['agent']['nrs']:.3f}",
                f"{o['agent']['esa']:.3f}",
                f"{o['agent']['mdt_m']:.2f}",
                *(f"{o[r]['nrs']:.3f}" for r in RULES),
                f"{o['agent']['nrs'] - o[best]['nrs']:+.3f} ({best})",
                f"{e['decisions_mean']:.1f}",
                f"{e['nodes_mean']:.0f} / {e['nodes_max']}",
                f"{100 * e['overflow_share']:.0f}",
                f"{100 * e['timeout_share']:.0f}",
                f"{e['target_changes_per_decision']:.2f}",
            ]
        )
    if not rows:
        return ""
    head = [
        "agent",
        "decisions",
        "NRS",
        "ESA",
        "MDT m",
        *(f"{r} NRS" for r in RULES),
        "NRS - best rule",
        "decisions/ep",
        "nodes mean / max",
        "overflow %",
        "timeout %",
        "target changes/decision",
    ]
    return (
        "\n\nOnline: ranking at the agent's own decisions (the true values of the candidates it chose "
        "between), beside the feature-free rules on the same decisions:\n\n" + markdown_table(head, rows)
    )


def failure_table(summaries: dict[str, dict[str, Any]]) -> str:
    """The failed episodes of each OVG agent by cause, overall and per
    distance bin; empty without OVG agents."""
    rows = []
    for name, s in summaries.items():
        for where, counts in s.get("failures", {}).items():
            failed = sum(counts.values())
            cells = [f"{counts[c]} ({100 * counts[c] / failed:.0f}%)" if counts[c] else "0" for c in FAILURE_CAUSES]
            rows.append([name, where, failed, *cells])
    if not rows:
        return ""
    return (
        "\n\nWhy episodes failed (one cause each, from the agent's own record, in the order of the columns; "
        f"stuck: not {PROGRESS_M} m from where it stood {STUCK_STEPS} steps before the end):\n\n"
        + markdown_table(["agent", "episodes", "failed", *FAILURE_CAUSES], rows)
    )


def _cell(stat: tuple[float, float], scale: float = 1.0) -> str:
    mean, half = stat
    if not np.isfinite(mean):
        return "-"
    if not np.isfinite(half):
        return f"{scale * mean:.1f}"
    return f"{scale * mean:.1f} ± {scale * half:.1f}"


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


PAPER_ROWS = {  # Table III's rows: (agent, the paper's name, its (SR, SPL))
    "random": ("random subgoal", PAPER_RESULTS.ablation_random),
    "commonsense-only": ("commonsense only", PAPER_RESULTS.ablation_commonsense_only),
    "visual-only": ("visual only", PAPER_RESULTS.ablation_visual_only),
    "ovgnav": ("OVG-Nav (both)", PAPER_RESULTS.ablation_both),
}
# The bounds beside Table III (the paper has none): what room-level semantics and geodesic values reach.
BOUND_ROWS = {
    "prior-oracle": "prior oracle (bound)",
    "room-oracle": "room oracle (bound)",
    "room-path-oracle": "room-path oracle (bound)",
    "oracle": "geodesic oracle (bound)",
}


def _key(summaries: dict, agent: str, setting: str, settings: tuple[str, ...]) -> str | None:
    """The summary name of ``agent`` in ``setting`` (None where it did not run)."""
    name = agent if len(settings) == 1 else f"{agent} ({setting})"
    return name if setting in settings and name in summaries else None


def _points(v: float) -> str:
    return f"{100 * v:+.1f}"


def paper_tables(
    summaries: dict[str, dict[str, Any]], settings: tuple[str, ...] = ("clean",), pairs: dict | None = None
) -> str:
    """Tables I-III of the paper, ours beside its published MP3D numbers
    (``config.PAPER_RESULTS``), each with the gain over random subgoals on the
    same episodes (paired, ± the 95% half-width): the comparison that carries
    over between their houses and ours. Empty where none of their agents ran.
    ``pairs``: :func:`paired_comparisons` where already computed (a reference
    missing from it is computed here)."""
    text = []
    pairs = pairs or {}
    paired = {st: {} for st in settings}
    for st in settings:
        ref = _key(summaries, "random", st, settings)
        if ref is not None:
            paired[st] = pairs[ref] if ref in pairs else paired_differences(summaries, ref)
    # Table I: OVG-Nav clean and noisy.
    rows = []
    papers = {"clean": PAPER_RESULTS.ovgnav_clean, "noisy": PAPER_RESULTS.ovgnav_noisy}
    paper_gain = {"clean": PAPER_RESULTS.ovgnav_clean[0] - PAPER_RESULTS.ablation_random[0]}
    for st in ("clean", "noisy"):
        k = _key(summaries, "ovgnav", st, settings)
        if k is None:
            continue
        o, (psr, pspl, pdts), gain = summaries[k]["overall"], papers[st], paired[st].get(k)
        rows.append(
            [
                st,
                o["episodes"],
                _cell(o["sr"], 100),
                _cell(o["spl"], 100),
                _cell(o["dts_m"]),
                f"{100 * psr:.1f}",
                f"{100 * pspl:.1f}",
                f"{pdts:.2f}",
                "-" if gain is None else _cell(gain["sr"], 100),
                _points(paper_gain[st]) if st in paper_gain else "-",
            ]
        )
    if rows:
        text.append(
            "Table I (OVG-Nav; the paper: MP3D val). SR / SPL in %; gain = SR minus random subgoals' on the same "
            "episodes (the paper: from its Table III, clean only):\n\n"
            + markdown_table(
                [
                    "setting",
                    "episodes",
                    "SR",
                    "SPL",
                    "DTS m",
                    "paper SR",
                    "paper SPL",
                    "paper DTS m",
                    "SR gain",
                    "paper",
                ],
                rows,
            )
        )
    # Table II: the OVGNet variants, online (at the agents' own decisions); the paper's are offline.
    rows = []
    for agent, paper in (
        ("visual-only", PAPER_RESULTS.ovgnet_without_commonsense),
        ("commonsense-only", None),
        ("ovgnav", PAPER_RESULTS.ovgnet_with_commonsense),
    ):
        k = _key(summaries, agent, "clean", settings)
        if k is None or "online" not in summaries[k]:
            continue
        on = summaries[k]["online"]
        best = max((r for r in on if r != "agent"), key=lambda r: on[r]["nrs"])
        rows.append(
            [
                {"visual-only": "without ψ (visual only)", "commonsense-only": "without φ (commonsense only)"}.get(
                    agent, "φ + ψ (the method)"
                ),
                on["agent"]["decisions"],
                f"{on['agent']['nrs']:.3f}",
                f"{on['agent']['esa']:.3f}",
                f"{on['agent']['mdt_m']:.2f}",
                f"{on['agent'].get('esa_ref', float('nan')):.3f} / {on['agent'].get('mdt_ref_m', float('nan')):.2f}",
                f"{on[best]['nrs']:.3f} ({best})",
                "-" if paper is None else f"{paper[0]:.3f}",
                "-" if paper is None else f"{paper[1]:.3f}",
            ]
        )
    if rows:
        text.append(
            "Table II (OVGNet). Ours online, at the agent's own decisions (ESA and MDT also as the reference "
            "code computes them: ESA per graph with ties wrong, MDT over all nodes), beside the best "
            "feature-free rule on the same decisions; the paper's offline, on its validation graphs:\n\n"
            + markdown_table(
                [
                    "OVGNet",
                    "decisions",
                    "NRS",
                    "ESA",
                    "MDT m",
                    "ESA / MDT m (reference code's)",
                    "best rule NRS",
                    "paper NRS",
                    "paper ESA",
                ],
                rows,
            )
        )
    # Table III: the ablation, clean.
    rows = []
    psr0, pspl0 = PAPER_RESULTS.ablation_random
    k_oracle = _key(summaries, "oracle", "clean", settings)
    headroom = None if k_oracle is None else paired["clean"].get(k_oracle) if "clean" in paired else None
    rows_of = [(a, label, paper) for a, (label, paper) in PAPER_ROWS.items()]
    for agent, label, paper in rows_of + [(a, label, None) for a, label in BOUND_ROWS.items()]:
        k = _key(summaries, agent, "clean", settings)
        if k is None:
            continue
        o, gain = summaries[k]["overall"], paired["clean"].get(k) if "clean" in paired else None
        share = "-"
        if gain is not None and headroom is not None and headroom["sr"][0] > 0:
            share = f"{gain['sr'][0] / headroom['sr'][0]:.0%}"
        rows.append(
            [
                label,
                o["episodes"],
                _cell(o["sr"], 100),
                _cell(o["spl"], 100),
                "-" if paper is None else f"{100 * paper[0]:.1f}",
                "-" if paper is None else f"{100 * paper[1]:.1f}",
                "-" if gain is None else _cell(gain["sr"], 100),
                "-" if gain is None else _cell(gain["spl"], 100),
                share,
                "-"
                if agent == "random" or paper is None
                else f"{_points(paper[0] - psr0)} / {_points(paper[1] - pspl0)}",
            ]
        )
    if len(rows) > 1:  # random subgoals alone compare with nothing
        text.append(
            "Table III (ablation, clean). SR / SPL in %; gains over random subgoals on the same episodes "
            "(paired), the paper's beside; the bounds below it, and each row's SR gain as a share of the "
            "geodesic oracle's (its headroom over random):\n\n"
            + markdown_table(
                [
                    "value function",
                    "episodes",
                    "SR",
                    "SPL",
                    "paper SR",
                    "paper SPL",
                    "SR gain",
                    "SPL gain",
                    "of the headroom",
                    "paper",
                ],
                rows,
            )
        )
    return "".join(t + "\n\n" for t in text) + ("All agents:\n\n" if text else "")


def markdown_report(
    summaries: dict[str, dict[str, Any]], settings: tuple[str, ...] = ("clean",), pairs: dict | None = None
) -> str:
    """Tables of several agents: the paper-shaped Tables I-III (where their
    agents ran), overall, paired differences against the first agent, by
    distance and by category, online ranking, failure causes. ``settings``:
    the settings run (with two, the names carry them: ``"ovgnav (noisy)"``);
    ``pairs``: :func:`paired_comparisons` of ``summaries`` where the caller
    has it (computed here otherwise)."""
    pairs = paired_comparisons(summaries) if pairs is None else pairs
    rows = [
        [
            name,
            s["overall"]["episodes"],
            _cell(s["overall"]["sr"], 100),
            _cell(s["overall"]["spl"], 100),
            _cell(s["overall"]["dts_m"]),
        ]
        for name, s in summaries.items()
    ]
    text = paper_tables(summaries, settings, pairs)
    text += markdown_table(["agent", "episodes", "SR %", "SPL %", "DTS m"], rows)
    seeds = [
        [
            name,
            len(s["per_model"]),
            " / ".join(_cell(m["sr"], 100) for m in s["per_model"]),
            f"{100 * np.std([m['sr'][0] for m in s['per_model']], ddof=1):.1f}",
            " / ".join(_cell(m["spl"], 100) for m in s["per_model"]),
        ]
        for name, s in summaries.items()
        if len(s.get("per_model", [])) > 1
    ]
    if seeds:
        text += (
            "\n\nTraining seeds pooled above; each model on its own share of the episodes (episode e ran "
            "with model e mod k):\n\n"
        )
        text += markdown_table(["agent", "models", "SR % per model", "SR spread (sd) %", "SPL % per model"], seeds)
    for ref, paired in pairs.items():
        prows = [
            [
                name,
                d["episodes"],
                _cell(d["sr"], 100),
                f"{d['mcnemar']['won']} / {d['mcnemar']['lost']}",
                f"{d['mcnemar']['p']:.3g}",
                _cell(d["spl"], 100),
                "[{:+.1f}, {:+.1f}]".format(*(100 * v for v in d["spl_bootstrap"][1:])),
            ]
            for name, d in paired.items()
        ]
        text += (
            f"\n\nAgainst {ref} on the same episodes (agent minus {ref}, per-episode differences in "
            "points, ± the 95% half-width; an interval that excludes 0 is a difference these episodes "
            "resolve; won / lost: episodes only the agent / only the reference succeeded in, with the exact "
            "McNemar p of that split; SPL bootstrap: paired percentile interval, 10,000 resamples):\n\n"
        )
        text += markdown_table(
            ["agent", "episodes", "SR diff", "won / lost", "McNemar p", "SPL diff", "SPL bootstrap 95%"], prows
        )
    bins = [label for _, _, label in DISTANCE_BINS]
    drows = []
    for name, s in summaries.items():
        row = [name]
        for label in bins:
            b = s["per_distance"].get(label)
            row.append("-" if b is None else f"{_cell(b['sr'], 100)} ({b['episodes']})")
        drows.append(row)
    text += "\n\nSR % by start-to-goal geodesic distance (episodes):\n\n"
    text += markdown_table(["agent", *bins], drows)
    cats = sorted({c for s in summaries.values() for c in s["per_category"]})
    crows = []
    for c in cats:
        row = [c]
        for s in summaries.values():
            b = s["per_category"].get(c)
            row.append("-" if b is None else f"{_cell(b['sr'], 100)} ({b['episodes']})")
        crows.append(row)
    text += "\n\nSR % per goal category (episodes):\n\n"
    text += markdown_table(["category", *summaries], crows)
    return text + online_table(summaries) + failure_table(summaries)
