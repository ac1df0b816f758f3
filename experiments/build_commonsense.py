"""Write ``data/commonsense.json`` with ovgjax's importer.

The rows come from a stored extract of real AtLocation tuples (ATOMIC-2020,
ConceptNet 5 CN-100K and ConceptNet 5 API edges); each row's original
tab-separated line is recovered from its recorded source, written to a
temporary file in the knowledge base's own layout, and read back by
``ovgjax.perception.commonsense.import_files``: the same path a user's own
download takes.

    python experiments/build_commonsense.py --extract ../shared/data/commonsense_atlocation.json
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
from pathlib import Path

from ovgjax.config import GOAL_CATEGORIES
from ovgjax.perception.commonsense import fold_report, import_files

# Knowledge-base heads that name each goal category (ovgjax's choice: exact
# names, synonyms and kinds of the object; no merely related objects).
SURFACE_FORMS = {
    "chair": [
        "chair",
        "armchair",
        "rocking chair",
        "office chair",
        "desk chair",
        "dining chair",
        "easy chair",
        "recliner",
        "swivel chair",
        "folding chair",
    ],
    "table": ["table", "coffee table", "kitchen table", "dining table", "dinner table", "side table", "end table"],
    "picture": [
        "picture",
        "painting",
        "picture frame",
        "photo",
        "photograph",
        "family photograph",
        "poster",
        "portrait",
    ],
    "cabinet": ["cabinet", "cupboard", "kitchen cabinet", "bathroom cabinet", "medicine cabinet", "file cabinet"],
    "cushion": ["cushion", "pillow", "throw pillow"],
    "sofa": ["sofa", "couch", "love seat", "loveseat", "sofa bed"],
    "bed": ["bed"],
    "chest_of_drawers": ["chest of drawers", "dresser", "bureau", "nightstand", "bedside table"],
    "plant": ["plant", "potted plant", "house plant", "houseplant", "pot plant"],
    "sink": ["sink", "washbasin", "wash basin", "bathroom sink", "kitchen sink"],
    "toilet": ["toilet", "commode"],
    "stool": ["stool", "bar stool", "footstool", "foot stool", "step stool", "ottoman"],
    "towel": ["towel", "bath towel", "hand towel", "beach towel"],
    "tv_monitor": ["tv", "tv set", "television", "television set", "monitor", "computer monitor"],
    "shower": ["shower", "shower stall"],
    "bathtub": ["bathtub", "tub", "bath tub"],
    "counter": ["counter", "countertop", "counter top", "kitchen counter", "kitchen island"],
    "fireplace": ["fireplace", "mantel", "mantle"],
    "gym_equipment": [
        "gym equipment",
        "exercise equipment",
        "exercise machine",
        "treadmill",
        "weight bench",
        "exercise bike",
        "stationary bike",
        "dumbbell",
    ],
    "seating": ["seating", "seat", "bench"],
    "clothes": ["clothes", "clothe", "clothing"],
}


def raw_lines(extract: dict) -> dict[str, list[str]]:
    """Original KB lines by layout ('atomic', 'cn100k', 'assertions')."""
    out = {"atomic": [], "cn100k": [], "assertions": []}
    for rows in extract["categories"].values():
        for r in rows:
            src = r["source_row"]
            if r["kb"] == "ATOMIC2020":
                m = re.search(r'Head: (.*)<sep>Tail: (.*)" ->', src) or re.search(
                    r"^[^:]*: (.*) @@ AtLocation\t(.*)$", src
                )
                if m:
                    out["atomic"].append(f"{m.group(1)}\tAtLocation\t{m.group(2)}")
                else:  # system_eval rows: "<file> Ln: head @@ AtLocation<TAB>tail"
                    out["atomic"].append(f"{r['head']}\tAtLocation\t{r['location']}")
            elif r["kb"] == "ConceptNet5/CN-100K":
                out["cn100k"].append(src.split(": ", 1)[1])
            else:
                m = re.search(r"(/c/en/\S+) /r/AtLocation (/c/en/\S+) w=([0-9.]+)", src)
                if m:
                    out["assertions"].append(
                        f"/a/[/r/AtLocation/,{m.group(1)}/,{m.group(2)}/]\t/r/AtLocation\t{m.group(1)}\t{m.group(2)}"
                        f"\t{json.dumps({'weight': float(m.group(3))})}"
                    )
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--extract", required=True, help="JSON extract of AtLocation rows")
    parser.add_argument(
        "--out", required=True, help="where to write the table (data/commonsense.json to rebuild the shipped one)"
    )
    args = parser.parse_args(argv)
    extract = json.loads(Path(args.extract).read_text())
    heads = {h: cat for cat, hs in SURFACE_FORMS.items() for h in hs}
    with tempfile.TemporaryDirectory() as tmp:
        files = []
        for name, lines in raw_lines(extract).items():
            path = Path(tmp) / f"{name}.tsv"
            path.write_text("\n".join(lines) + "\n", encoding="utf-8")
            files.append(path)
        table = import_files(files, heads)
        counts = fold_report(files, heads)
    empty = [c for c in GOAL_CATEGORIES if not table[c]]
    for c in empty:  # no home location in the rows: fall back to the object's own name
        table[c] = [(c.replace("_", " "), 1.0)]
    doc = {
        "about": "ovgjax commonsense prior: for each goal category, the room types of a home its AtLocation "
        "assertions name or imply, with weights summing to 1 (ovgjax.perception.commonsense).",
        "source": "Built by experiments/build_commonsense.py with ovgjax's importer from real AtLocation rows of "
        "ATOMIC-2020 (allenai, CC BY 4.0; via the natural-instructions task1207 and comet-atomic-2020 "
        "system_eval extracts) and ConceptNet 5 (CN-100K, Li et al. 2016; ConceptNet API edges; CC BY-SA "
        "4.0). Folded by ovgjax's importer: one row per assertion, ConceptNet edge weights (1 without), places "
        "mapped onto room types by PLACE_ROOMS, places that name no room dropped.",
        "fallback_to_name": empty,
        "surface_forms": SURFACE_FORMS,
        "support": {c: counts[c]._asdict() for c in GOAL_CATEGORIES},
        "locations": table,
    }
    Path(args.out).write_text(json.dumps(doc, indent=1))
    print(f"wrote {args.out}")
    for c in GOAL_CATEGORIES:
        n = counts[c]
        print(
            f"  {c:>16} ({n.folded} of {n.assertions} assertions in a room, weight {n.weight:.1f}): "
            + ", ".join(f"{p} {w:.2f}" for p, w in table[c])
        )


if __name__ == "__main__":
    main()
