"""``ovgjax bench prior``: the commonsense prior's rooms beside the houses'.

For each goal category: the room-type distribution of the shipped prior
(``data/commonsense.json``, folded from ATOMIC-2020 / ConceptNet rows) and
the share of the category's instances by room type in a preset's houses
(both splits), the prior's first room type and whether it is among the
houses' two most frequent, Spearman's rank correlation of the two over the
ten room types, and how many of the category's knowledge-base assertions
the fold placed in a room (the thin categories: fewer than ``--thin``, or
none, where the prior falls back to the object's own name). Host only, no
compilation.

    ovgjax bench prior [--preset mp3d-like]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ovgjax.bench import bench_parser, finish
from ovgjax.benchmark import machine_info, markdown_table
from ovgjax.checks import fail_unwritable, positive_int
from ovgjax.data import load_table
from ovgjax.eval.signal import prior_agreement
from ovgjax.perception.commonsense import commonsense_table
from ovgjax.progress import Progress
from ovgjax.scene import PRESETS, generate_house, house_seeds
from ovgjax.scene.house import room_shares


def _top(dist: dict[str, float], k: int = 3) -> str:
    return ", ".join(f"{r.replace('_', ' ')} {w:.2f}" for r, w in sorted(dist.items(), key=lambda kv: -kv[1])[:k])


def _agreement_table(rows: list[dict], thin_below: int) -> str:
    """The table of ``prior_agreement``'s rows, each marked with the shipped
    table's support for its goal (``thin``: fewer folded assertions than
    ``thin_below``, or placed by its own name); the rows gain those fields."""
    doc_table = load_table("commonsense.json")
    support = doc_table.get("support", {})
    fallback = set(doc_table.get("fallback_to_name", []))
    table_rows = []
    for r in rows:
        s = support.get(r["goal"], {})
        folded = s.get("folded", 0)
        r["folded_assertions"], r["assertions"] = folded, s.get("assertions", 0)
        r["thin"] = r["goal"] in fallback or folded < thin_below
        table_rows.append(
            [
                r["goal"],
                f"{folded} / {r['assertions']}" + (" (thin)" if r["thin"] else ""),
                _top(r["prior"]) if r["prior"] else f"(its own name: {r['goal'].replace('_', ' ')})",
                _top(r["houses"]),
                "yes" if r["agrees"] else "no",
                "-" if not np.isfinite(r["spearman"]) else f"{r['spearman']:+.2f}",
            ]
        )
    return markdown_table(
        ["goal", "assertions in a room", "prior (top 3)", "houses (top 3)", "first in houses' top 2", "Spearman"],
        table_rows,
    )


def main(argv: list[str] | None = None) -> dict:
    parser = bench_parser("prior", __doc__, "results/bench/prior.json")
    parser.add_argument("--preset", default="mp3d-like", choices=sorted(PRESETS), help="whose houses")
    parser.add_argument("--thin", type=positive_int, default=3, help="fewer folded assertions than this is thin")
    args = parser.parse_args(argv)
    fail_unwritable(parser, "--out", Path(args.out), folder=False)
    preset = PRESETS[args.preset]
    seeds = house_seeds(preset, "train") + house_seeds(preset, "val")
    bar = Progress(len(seeds), "houses", waiting="generating")
    houses = []
    for i, seed in enumerate(seeds):
        houses.append(generate_house(seed, preset.house))
        bar.update(i + 1)
    bar.close()
    shares = room_shares(houses)
    rows = prior_agreement(commonsense_table(), shares)
    table = _agreement_table(rows, args.thin)
    agree = sum(r["agrees"] for r in rows)
    rho = np.array([r["spearman"] for r in rows], np.float64)
    thin = [r["goal"] for r in rows if r["thin"]]
    doc = {
        "benchmark": "prior",
        "preset": args.preset,
        "houses": len(houses),
        "agrees": agree,
        "goals": rows,
        "median_spearman": float(np.nanmedian(rho)),
        "thin": thin,
        "machine": machine_info(),
    }
    finish(
        args.out,
        doc,
        table,
        f"the prior's first room type is among the houses' two most frequent for {agree} of {len(rows)} goals; "
        f"median Spearman {np.nanmedian(rho):+.2f} over {np.isfinite(rho).sum()} goals; thin: {', '.join(thin)}; "
        f"{len(houses)} houses",
    )
    return doc


if __name__ == "__main__":
    main()
