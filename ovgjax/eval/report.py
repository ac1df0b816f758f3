"""Report text of an evaluation: the paper's Tables I-III beside ours, the
paired comparisons, failure causes and the online ranking, as markdown.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ovgjax.benchmark import markdown_table
from ovgjax.config import PAPER_RESULTS
from ovgjax.eval.stats import DISTANCE_BINS, FAILURE_CAUSES, STUCK_STEPS, paired_comparisons, paired_differences
from ovgjax.nav.ovgnav import PROGRESS_M


def _online_cells(o: dict[str, dict[str, float]], esa: bool) -> list:
    """An online summary's cells: the agent's decisions, NRS, (ESA,) MDT, each
    rule's NRS on the same decisions and the agent's margin over the best."""
    from ovgjax.ovg.ranking import RULES

    a = o["agent"]
    best = max(RULES, key=lambda r: o[r]["nrs"])
    return [
        a["decisions"],
        f"{a['nrs']:.3f}",
        *([f"{a['esa']:.3f}"] if esa else []),
        f"{a['mdt_m']:.2f}",
        *(f"{o[r]['nrs']:.3f}" for r in RULES),
        f"{a['nrs'] - o[best]['nrs']:+.3f} ({best})",
    ]


def online_table(summaries: dict[str, dict[str, Any]]) -> str:
    """Online NRS of each OVG agent's own decisions, beside the feature-free
    rules' on the same decisions; empty without OVG agents."""
    from ovgjax.ovg.ranking import RULES

    rows = []
    for name, s in summaries.items():
        if "online" not in s:
            continue
        e = s["episode_stats"]
        rows.append(
            [
                name,
                *_online_cells(s["online"], esa=True),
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


def target_table(summaries: dict[str, dict[str, Any]]) -> str:
    """Online NRS of each OVG agent's new targets only (the first decision
    and every change of target), beside the rules on the same decisions: a
    committed agent re-decides at every hop towards its target, and the
    per-decision table scores that target again each time; empty without
    OVG agents."""
    from ovgjax.ovg.ranking import RULES

    rows = []
    for name, s in summaries.items():
        if "online_targets" not in s:
            continue
        rows.append([name, *_online_cells(s["online_targets"], esa=False)])
    if not rows:
        return ""
    head = ["agent", "targets", "NRS", "MDT m", *(f"{r} NRS" for r in RULES), "NRS - best rule"]
    return (
        "\n\nOnline, per target: the same ranking at the decisions that chose a new target only (the first "
        "decision and every change of target), beside the rules on the same decisions:\n\n" + markdown_table(head, rows)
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
    return text + online_table(summaries) + target_table(summaries) + failure_table(summaries)
