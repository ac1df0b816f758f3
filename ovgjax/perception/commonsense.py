"""The commonsense prior: goal category -> weighted AtLocation phrases.

OVG-Nav asks COMET-ATOMIC 2020 where a goal object is likely found
("AtLocation"); ovgjax ships the answer as a table, ``data/commonsense.json``,
built by :func:`import_files` from knowledge-base rows, and a user can rebuild
it from their own ATOMIC-2020 or ConceptNet download:

    ovgjax build commonsense FILE.tsv [FILE ...] --out data/commonsense.json

Accepted tab-separated layouts, detected per line:
  * ATOMIC-2020 ``head<TAB>AtLocation<TAB>tail``;
  * CN-100K / OMCS ``AtLocation<TAB>head<TAB>tail``;
  * ConceptNet 5 assertions ``uri<TAB>/r/AtLocation<TAB>/c/en/head<TAB>/c/en/tail<TAB>{json}``
    (its ``weight`` is used).
Heads map to goal categories through the table's ``surface_forms``; tails are
normalised (lower case, articles and leading prepositions dropped, a few
lemmatised forms mended). Only places inside a home are kept by default
(``ROOM_SYNONYMS``: a phrase naming a room type, or containing one, unless a
``NOT_HOME`` word marks it as a shop, office building and the like); each
category keeps its ``top_k`` phrases with weights summing to 1.
A phrase's score is its number of supporting rows plus
``CONCEPTNET_WEIGHT_SCALE`` times its summed ConceptNet weight.
"""

from __future__ import annotations

import collections
import json
import re
from collections.abc import Iterable
from pathlib import Path

from ovgjax.config import GOAL_CATEGORIES
from ovgjax.data import load_table

# Phrases that name a place in a home, by ovgjax room type.
ROOM_SYNONYMS: dict[str, tuple[str, ...]] = {
    "bathroom": ("bathroom", "restroom", "washroom", "lavatory", "powder room", "toilet room"),
    "bedroom": ("bedroom", "bed room", "guest room", "dorm room", "motel room", "hotel room", "nursery"),
    "kitchen": ("kitchen", "pantry", "breakfast nook"),
    "living_room": ("living room", "family room", "den", "lounge", "sitting room", "parlor", "parlour"),
    "dining_room": ("dining room", "dine room", "dinner table"),
    "office": ("office", "study", "cubicle", "library"),
    "hallway": ("hallway", "hall", "corridor", "foyer", "entryway", "lobby"),
    "laundry_room": ("laundry", "utility room", "laundromat"),
    "rec_room": ("gym", "game room", "rec room", "recreation room", "playroom", "basement"),
    "garage": ("garage", "workshop", "shed"),
}
_LEMMAS = {
    "live room": "living room",
    "livingroom": "living room",
    "livin room": "living room",
    "dine room": "dining room",
    "clothe": "clothes",
    "build": "building",
}
_DROP = re.compile(r"^(in|at|on|inside|into|under|near|by)\s+|^(a|an|the|your|my|his|her|their|our)\s+")


# A ConceptNet edge weight counts this much of a supporting row: it breaks
# ties between phrases without swamping the number of rows.
CONCEPTNET_WEIGHT_SCALE = 0.1


def normalise(phrase: str) -> str:
    """Lower case, ``_`` to space, leading prepositions and articles dropped."""
    p = phrase.strip().lower().replace("_", " ")
    prev = None
    while prev != p:
        prev, p = p, _DROP.sub("", p).strip()
    return _LEMMAS.get(p, p)


# Words that mark a place outside a home even when it names a room ("post
# office", "office supply store", "army barrack").
NOT_HOME: tuple[str, ...] = (
    "store",
    "shop",
    "post",
    "barrack",
    "build",
    "building",
    "school",
    "hospital",
    "station",
    "airport",
    "mall",
    "restaurant",
    "hotel lobby",
    "prison",
    "church",
)


def room_of(phrase: str) -> str | None:
    """The ovgjax room type a location phrase inside a home names, or None."""
    if any(re.search(rf"\b{re.escape(w)}\b", phrase) for w in NOT_HOME):
        return None
    for room, names in ROOM_SYNONYMS.items():
        for n in names:
            if re.search(rf"\b{re.escape(n)}\b", phrase):
                return room
    return None


def parse_line(line: str) -> tuple[str, str, float] | None:
    """(head, tail, extra weight) of an AtLocation row, or None for other rows.

    Raises:
      ValueError: for a line with fewer than three tab-separated fields.
    """
    parts = line.rstrip("\n").split("\t")
    if len(parts) < 3:
        raise ValueError(f"expected at least 3 tab-separated fields, got {len(parts)}: {line[:80]!r}")
    if parts[1] == "/r/AtLocation" and len(parts) >= 4:
        head = parts[2].split("/")[3] if parts[2].startswith("/c/") else parts[2]
        tail = parts[3].split("/")[3] if parts[3].startswith("/c/") else parts[3]
        weight = 0.0
        if len(parts) >= 5 and parts[4].startswith("{"):
            weight = float(json.loads(parts[4]).get("weight", 0.0))
        return normalise(head), normalise(tail), weight
    if parts[0] == "AtLocation":
        return normalise(parts[1]), normalise(parts[2]), 0.0
    if parts[1] == "AtLocation":
        return normalise(parts[0]), normalise(parts[2]), 0.0
    return None


def surface_forms() -> dict[str, str]:
    """Knowledge-base head -> goal category, from ``data/commonsense.json``."""
    table = load_table("commonsense.json")
    return {h: cat for cat, heads in table["surface_forms"].items() for h in heads}


def build_table(
    rows: Iterable[tuple[str, str, float]], heads: dict[str, str], top_k: int = 6, home_only: bool = True
) -> dict[str, list[tuple[str, float]]]:
    """Category -> [(location phrase, weight)] from parsed rows (weights sum to 1)."""
    score: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for head, tail, extra in rows:
        cat = heads.get(head)
        if cat is None or not tail:
            continue
        if home_only and room_of(tail) is None:
            continue
        score[cat][tail] += 1.0 + CONCEPTNET_WEIGHT_SCALE * extra
    out = {}
    for cat in GOAL_CATEGORIES:
        best = score[cat].most_common(top_k)
        total = sum(w for _, w in best)
        out[cat] = [(p, round(w / total, 4)) for p, w in best] if total else []
    return out


def import_files(
    paths: list[str | Path], heads: dict[str, str] | None = None, top_k: int = 6, home_only: bool = True
) -> dict[str, list[tuple[str, float]]]:
    """Build the table from knowledge-base files (layouts in the module doc).

    Raises:
      ValueError: naming the file and line of a malformed row.
    """
    heads = heads if heads is not None else surface_forms()
    rows = []
    for path in paths:
        path = Path(path)
        with path.open(encoding="utf-8") as f:
            for n, line in enumerate(f, 1):
                if not line.strip():
                    continue
                try:
                    row = parse_line(line)
                except ValueError as err:
                    raise ValueError(f"{path}:{n}: {err}") from err
                if row is not None:
                    rows.append(row)
    return build_table(rows, heads, top_k, home_only)


def commonsense_table() -> dict[str, list[tuple[str, float]]]:
    """The shipped table: goal category -> [(phrase, weight)]."""
    table = load_table("commonsense.json")["locations"]
    missing = [c for c in GOAL_CATEGORIES if not table.get(c)]
    if missing:
        raise ValueError(f"data/commonsense.json: no locations for {missing}")
    return {c: [(p, float(w)) for p, w in table[c]] for c in GOAL_CATEGORIES}
