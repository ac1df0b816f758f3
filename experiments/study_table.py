"""The offline Table II analogue of a study's trainings: each model's loss on
the unseen validation houses against the constant prediction's, and its
ranking (NRS) against random and the best feature-free rule on the same
snapshots, overall, on oracle paths and on the agent's own graphs.

    python experiments/study_table.py DIR    # DIR/train/NAME/summary.json of each training

Prints a Markdown table and writes DIR/table.json.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ovgjax.benchmark import markdown_table
from ovgjax.files import write_json

ORDER = ("paper", "transfer", "visual-only", "commonsense-only", "geometry-only")


def _rule(part: dict) -> str:
    best = max(part["rules"].items(), key=lambda kv: kv[1]["nrs"])
    return f"{best[1]['nrs']:.3f} ({best[0].replace('_', ' ')})"


def main(argv: list[str] | None = None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        raise SystemExit("usage: study_table.py DIR")
    root = Path(argv[0])
    found = {p.parent.name: json.loads(p.read_text()) for p in sorted((root / "train").glob("*/summary.json"))}
    if not found:
        raise SystemExit(f"study_table.py: no DIR/train/*/summary.json under {root}")
    names = [n for n in ORDER if n in found] + sorted(set(found) - set(ORDER))
    rows, doc = [], {}
    for name in names:
        s = found[name]
        val = s["val"]
        agent = val["by_source"].get("random", {})
        oracle = val["by_source"].get("oracle", {})
        kept = s.get("best_step", s["step"])
        rows.append(
            [
                name,
                f"{kept} / {s['step']}",
                f"{val['loss']:.4f}",
                f"{val['const_loss']:.4f}",
                f"{val['nrs']:.3f}",
                f"{val['random_nrs']:.3f}",
                _rule(val),
                f"{agent.get('nrs', float('nan')):.3f}",
                _rule(agent) if agent else "-",
                f"{oracle.get('nrs', float('nan')):.3f}",
                _rule(oracle) if oracle else "-",
                f"{val['esa']:.3f}",
                f"{val['mdt_m']:.2f}",
            ]
        )
        doc[name] = {
            "kept_step": kept,
            "steps": s["step"],
            "train_snapshots": s.get("train_snapshots"),
            "dev_snapshots": s.get("dev_snapshots"),
            "val_snapshots": s.get("val_snapshots"),
            "val": {k: v for k, v in val.items() if k != "by_source"},
            "agent_graphs": agent,
            "oracle_paths": oracle,
            "select": s.get("select"),
        }
    print(
        markdown_table(
            [
                "model",
                "kept step / steps",
                "val loss",
                "constant's",
                "NRS",
                "random",
                "best rule",
                "NRS, agent graphs",
                "best rule, agent graphs",
                "NRS, oracle paths",
                "best rule, oracle paths",
                "ESA",
                "MDT m",
            ],
            rows,
        )
    )
    write_json(root / "table.json", doc)
    return doc


if __name__ == "__main__":
    main()
