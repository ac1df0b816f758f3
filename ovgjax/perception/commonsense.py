"""The commonsense prior: goal category -> the room types of a home it is found in.

OVG-Nav asks COMET-ATOMIC 2020 where a goal object is likely found
("AtLocation"); ovgjax ships the answer as a table, ``data/commonsense.json``,
built by :func:`import_files` from knowledge-base rows, and a user can rebuild
it from their own ATOMIC-2020 or ConceptNet download:

    ovgjax build commonsense FILE.tsv [FILE ...] --out my-commonsense.json

Accepted tab-separated layouts, detected per line:
  * ATOMIC-2020 ``head<TAB>AtLocation<TAB>tail``;
  * CN-100K / OMCS ``AtLocation<TAB>head<TAB>tail``;
  * ConceptNet 5 assertions ``uri<TAB>/r/AtLocation<TAB>/c/en/head<TAB>/c/en/tail<TAB>{json}``
    (its ``weight`` is used).

Heads map to goal categories through the table's ``surface_forms``; tails are
normalised (lower case, articles and leading prepositions dropped, a few
lemmatised forms and misspellings mended).

**Aggregation** (:func:`build_table`). A knowledge base answers "where is a
bed?" with the places of the whole world (a house, a hospital, a hotel room,
a basement); a house has ten room types. So the rows are folded onto those:

1. *One row per assertion.* ATOMIC-2020 took its AtLocation tuples from
   ConceptNet, so the same (head, tail) read from several files counts once,
   with the largest weight any of them gives it.
2. *Weights as the knowledge base gives them.* A ConceptNet 5 edge carries a
   weight (it grows with the number of contributors who asserted it); a row
   without one (ATOMIC-2020, CN-100K) weighs 1.
3. *Places folded onto room types* by :data:`PLACE_ROOMS`, an explicit table
   written from what the words mean, not from the house generator: a room's
   name and its synonyms; a room of the same kind outside a home (a hotel
   room is a bedroom); furniture or fixtures that belong to one kind of room
   (a dresser, a closet: bedroom; a desk: office; a washing machine: laundry
   room); a phrase naming two rooms is split between them. Places a home
   does not have (a hospital, a stadium), places of every room (a wall, a
   corner, a shelf) and a home without a room (a house, an apartment) tell
   nothing about the room and are dropped; :func:`fold_report` counts them.
4. A category with no row left keeps its own name as its place
   (``fallback_to_name``): the knowledge base is silent there.

Each category's places are then room-type names with weights summing to 1,
in descending order, which is what :func:`ovgjax.perception.goal_tables`
embeds.
"""

from __future__ import annotations

import collections
import json
import re
from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

from ovgjax.config import GOAL_CATEGORIES
from ovgjax.data import load_table
from ovgjax.scene.vocab import ROOM_TYPES

# Normalised place phrase -> the room types of a home it names or implies
# (module doc, step 3). Written from the words' meaning; extend it for a
# knowledge base with other phrasings.
PLACE_ROOMS: dict[str, tuple[str, ...]] = {
    # Rooms, their synonyms, and rooms of the same kind outside a home.
    **dict.fromkeys(
        (
            "bedroom",
            "master bedroom",
            "guest room",
            "someone bedroom",
            "neighbour bedroom",
            "kid's room",
            "kid room",
            "teenager's room",
            "baby nursery",
            "nursery",
            "dorm room",
            "college dorm room",
            "college dormitory room",
            "hotel room",
            "motel room",
        ),
        ("bedroom",),
    ),
    **dict.fromkeys(
        ("bathroom", "restroom", "washroom", "lavatory", "powder room", "ensuite room", "bathroom or army barrack"),
        ("bathroom",),
    ),
    **dict.fromkeys(("kitchen", "own kitchen", "pantry", "breakfast nook"), ("kitchen",)),
    **dict.fromkeys(
        ("living room", "family room", "den", "lounge", "lounge room", "sitting room", "parlor", "parlour"),
        ("living_room",),
    ),
    "lounge or living room": ("living_room",),
    **dict.fromkeys(("dining room", "formal dining room"), ("dining_room",)),
    **dict.fromkeys(("office", "study", "study room", "home office", "library"), ("office",)),
    **dict.fromkeys(("hallway", "hall", "corridor", "foyer", "entryway", "lobby"), ("hallway",)),
    **dict.fromkeys(("laundry room", "laundry", "utility room"), ("laundry_room",)),
    **dict.fromkeys(
        ("rec room", "recreation room", "game room", "playroom", "gym", "home gym", "basement"), ("rec_room",)
    ),
    **dict.fromkeys(("garage", "workshop"), ("garage",)),
    # Phrases that name two rooms.
    "kitchen or bathroom": ("kitchen", "bathroom"),
    "bathroom and kitchen": ("kitchen", "bathroom"),
    # Furniture and fixtures that belong to one kind of room.
    **dict.fromkeys(("bed", "dresser", "closet", "wardrobe", "nightstand"), ("bedroom",)),
    **dict.fromkeys(("shower", "shower stall", "bathtub", "linen closet"), ("bathroom",)),
    **dict.fromkeys(("cupboard", "refrigerator", "stove"), ("kitchen",)),
    **dict.fromkeys(
        ("sofa", "couch", "back of sofa", "front of couch", "front of television set", "coffee table"), ("living_room",)
    ),
    **dict.fromkeys(("desk", "surface of desk"), ("office",)),
    **dict.fromkeys(("washing machine", "dryer", "clothes dryer"), ("laundry_room",)),
    "hamper": ("bedroom", "bathroom", "laundry_room"),
}

# A home without a room: these rows say "in a home" and nothing about where.
GENERIC_HOME: tuple[str, ...] = (
    "house",
    "home",
    "homes",
    "apartment",
    "room",
    "loft",
    "flat",
    "inner room",
    "most rooms",
    "person home",
    "person's home",
    "someones house",
    "neighbor's house",
    "friend's house",
    "relatives house",
    "relative house",
    "new england home",
    "bachelor pad",
)

_LEMMAS = {
    "live room": "living room",
    "livingroom": "living room",
    "livin room": "living room",
    "dine room": "dining room",
    "bedrom": "bedroom",
    "clothe": "clothes",
    "build": "building",
}
_DROP = re.compile(r"^(in|at|on|inside|into|under|near|by)\s+|^(a|an|the|your|my|his|her|their|our)\s+")


def normalise(phrase: str) -> str:
    """Lower case, ``_`` to space, leading prepositions and articles dropped, lemmas mended."""
    p = phrase.strip().lower().replace("_", " ")
    prev = None
    while prev != p:
        prev, p = p, _DROP.sub("", p).strip()
    return _LEMMAS.get(p, p)


def rooms_of(place: str) -> tuple[str, ...]:
    """The room types a normalised place phrase names or implies (empty: it tells nothing of a room)."""
    return PLACE_ROOMS.get(place, ())


def parse_line(line: str) -> tuple[str, str, float] | None:
    """(head, tail, ConceptNet weight or 0) of an AtLocation row, or None for other rows.

    Raises:
      ValueError: for a line with fewer than three tab-separated fields, or a
        ConceptNet weight that is not a finite number >= 0.
    """
    parts = line.rstrip("\n").split("\t")
    if len(parts) < 3:
        raise ValueError(f"expected at least 3 tab-separated fields, got {len(parts)}: {line[:80]!r}")
    if parts[1] == "/r/AtLocation" and len(parts) >= 4:
        head = parts[2].split("/")[3] if parts[2].startswith("/c/") else parts[2]
        tail = parts[3].split("/")[3] if parts[3].startswith("/c/") else parts[3]
        weight = 0.0
        if len(parts) >= 5 and parts[4].startswith("{"):
            try:
                weight = float(json.loads(parts[4]).get("weight", 0.0))
            except (json.JSONDecodeError, TypeError, ValueError, AttributeError) as err:
                raise ValueError(f"the assertion's JSON has no readable weight ({err}): {parts[4][:80]!r}") from None
            if not weight >= 0.0 or weight == float("inf"):
                raise ValueError(f"ConceptNet weight must be a finite number >= 0, got {weight}")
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


class FoldCounts(NamedTuple):
    """What the fold did with one category's assertions (module doc).

    Attributes:
      assertions: distinct (head, tail) rows of the category; folded: those
      placed in a room type; generic: a home without a room; dropped: the
      rest (no home has it, or every room does); weight: the folded rows'
      summed weight.
    """

    assertions: int
    folded: int
    generic: int
    dropped: int
    weight: float


def assertions(
    rows: Iterable[tuple[str, str, float]], heads: dict[str, str]
) -> dict[str, dict[tuple[str, str], float]]:
    """Category -> {(head, tail): weight}: one entry per assertion, with the
    largest weight any row gives it (a row without a ConceptNet weight: 1)."""
    out: dict[str, dict[tuple[str, str], float]] = collections.defaultdict(dict)
    for head, tail, weight in rows:
        cat = heads.get(head)
        if cat is None or not tail:
            continue
        w = weight if weight > 0 else 1.0
        out[cat][head, tail] = max(out[cat].get((head, tail), 0.0), w)
    return out


def fold(found: dict[tuple[str, str], float]) -> tuple[dict[str, float], FoldCounts]:
    """One category's assertions folded onto room types: ({room type: summed
    weight}, counts)."""
    rooms: dict[str, float] = collections.defaultdict(float)
    folded = generic = dropped = 0
    for (_, tail), w in found.items():
        names = rooms_of(tail)
        if names:
            folded += 1
            for r in names:
                rooms[r] += w / len(names)
        elif tail in GENERIC_HOME:
            generic += 1
        else:
            dropped += 1
    return dict(rooms), FoldCounts(len(found), folded, generic, dropped, float(sum(rooms.values())))


def build_table(rows: Iterable[tuple[str, str, float]], heads: dict[str, str]) -> dict[str, list[tuple[str, float]]]:
    """Category -> [(room type phrase, weight)] from parsed rows (weights sum
    to 1, largest first; ties in ``ROOM_TYPES`` order); [] where no row folds."""
    found = assertions(rows, heads)
    out = {}
    for cat in GOAL_CATEGORIES:
        rooms, counts = fold(found.get(cat, {}))
        ranked = sorted(rooms.items(), key=lambda kv: (-kv[1], ROOM_TYPES.index(kv[0])))
        out[cat] = [(r.replace("_", " "), round(w / counts.weight, 4)) for r, w in ranked] if counts.weight else []
    return out


def read_rows(paths: list[str | Path]) -> list[tuple[str, str, float]]:
    """The AtLocation rows of knowledge-base files (layouts in the module doc).

    Raises:
      ValueError: naming the file and line of a malformed row, or a file that
        cannot be read.
    """
    rows = []
    for path in paths:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise ValueError(f"{path}: cannot read it as a UTF-8 knowledge-base file ({err})") from err
        for n, line in enumerate(text.splitlines(), 1):
            if not line.strip():
                continue
            try:
                row = parse_line(line)
            except ValueError as err:
                raise ValueError(f"{path}:{n}: {err}") from err
            if row is not None:
                rows.append(row)
    return rows


def import_files(paths: list[str | Path], heads: dict[str, str] | None = None) -> dict[str, list[tuple[str, float]]]:
    """Build the table from knowledge-base files (module doc).

    Raises:
      ValueError: naming the file and line of a malformed row.
    """
    return build_table(read_rows(paths), heads if heads is not None else surface_forms())


def fold_report(paths: list[str | Path], heads: dict[str, str] | None = None) -> dict[str, FoldCounts]:
    """Category -> what the fold did with its assertions in ``paths``."""
    found = assertions(read_rows(paths), heads if heads is not None else surface_forms())
    return {cat: fold(found.get(cat, {}))[1] for cat in GOAL_CATEGORIES}


def commonsense_table() -> dict[str, list[tuple[str, float]]]:
    """The shipped table: goal category -> [(phrase, weight)]."""
    table = load_table("commonsense.json")["locations"]
    missing = [c for c in GOAL_CATEGORIES if not table.get(c)]
    if missing:
        raise ValueError(f"data/commonsense.json: no locations for {missing}")
    return {c: [(p, float(w)) for p, w in table[c]] for c in GOAL_CATEGORIES}


def room_distribution(places: list[tuple[str, float]]) -> dict[str, float]:
    """{room type: weight} of a category's places (the room-type phrases of
    :func:`build_table`; a fallback to the object's own name gives {})."""
    names = {r.replace("_", " "): r for r in ROOM_TYPES}
    return {names[p]: w for p, w in places if p in names}
