"""Trajectory stores on disk: npz shards, a manifest with SHA-256 checksums.

    <dir>/manifest.json           format, counts, per-shard file / sha256 / sizes, config
    <dir>/shard-00000.npz ...     TrajectoryStore fields (a shard's own feature table)

Shards are written to a temporary name and renamed, and the manifest last,
so a crash never leaves a store that claims data it lacks. Loading checks
every checksum and names the bad file.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from ovgjax.dataset.snapshots import TrajectoryStore, concat, naive_snapshot_bytes, nbytes
from ovgjax.files import read_npz, unreadable, write_json, write_npz

FORMAT = "ovgjax-ovg-store"
# 2: superseded placeholder values, decision-step snapshots, label masks, sources;
# 3: the scene encoder's features (ovgjax.perception.make_scene_encoder), each trajectory's house.
VERSION = 3


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_shard(folder: Path, index: int, store: TrajectoryStore) -> dict[str, Any]:
    """Write one shard atomically; returns its manifest entry."""
    folder.mkdir(parents=True, exist_ok=True)
    name = f"shard-{index:05d}.npz"
    write_npz(folder / name, store._asdict(), compressed=True)
    return {
        "file": name,
        "sha256": _sha256(folder / name),
        "bytes": (folder / name).stat().st_size,
        "trajectories": int(store.pos.shape[0]),
        "snapshots": int(store.snapshots.shape[0]),
    }


def write_manifest(
    folder: Path, shards: list[dict[str, Any]], config: dict[str, Any], naive_bytes_per_snapshot: int
) -> Path:
    snapshots = sum(s["snapshots"] for s in shards)
    on_disk = sum(s["bytes"] for s in shards)
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "shards": shards,
        "trajectories": sum(s["trajectories"] for s in shards),
        "snapshots": snapshots,
        "bytes_on_disk": on_disk,
        "bytes_per_snapshot": on_disk / max(snapshots, 1),
        "naive_bytes_per_snapshot": naive_bytes_per_snapshot,
        "config": config,
    }
    return write_json(folder / "manifest.json", doc)


def save_store(
    folder: str | Path, stores: list[TrajectoryStore], config: dict[str, Any], append: bool = False
) -> dict[str, Any]:
    """Write ``stores`` as shards plus the manifest; returns the manifest.

    With ``append`` the shards are added to the store already in ``folder``
    (a new round of collection, e.g. with the latest model: DAgger); its
    configuration must match except for the collecting policies, which
    accumulate in ``config["rounds"]``.
    """
    folder = Path(folder)
    entries, first = [], 0
    if append and (folder / "manifest.json").is_file():
        old = check_append(folder, config)
        entries, first = list(old["shards"]), len(old["shards"])
        config = {**config, "rounds": old["config"].get("rounds", []) + config.get("rounds", [])}
    entries += [write_shard(folder, first + i, s) for i, s in enumerate(stores)]
    naive = naive_snapshot_bytes(stores[0]) if stores else 0
    write_manifest(folder, entries, config, naive)
    return json.loads((folder / "manifest.json").read_text())


# The settings a round of collection changes: the rounds it adds, and the
# collection's id (the splits of one ``generate ovgs`` share one, so ``train``
# can tell a store whose splits come from different runs).
APPENDED = ("rounds", "collection")


def check_splits(train: dict[str, Any], val: dict[str, Any], folder: str | Path) -> None:
    """Refuse a store whose ``train/`` and ``val/`` manifests are not the two
    splits of one collection: each must name its own split, and both the same
    collection id (stores from before the id carry none, and pass).

    Raises:
      ValueError: naming the folder and what does not match.
    """
    folder = Path(folder)
    for name, manifest in (("train", train), ("val", val)):
        got = manifest["config"].get("split")
        if got is not None and got != name:
            raise ValueError(
                f"{folder / name / 'manifest.json'}: holds the {got!r} split, not {name!r}; "
                "collect the store again (ovgjax generate ovgs)"
            )
    a, b = train["config"].get("collection"), val["config"].get("collection")
    if (a or b) and a != b:
        raise ValueError(
            f"{folder}: train/ and val/ come from different collections ({a} and {b}: a run "
            "replaced or appended to one split only); collect the store again (ovgjax generate ovgs)"
        )


def publish_splits(staging: Path, out: Path, splits) -> None:
    """Move the finished stores ``staging/<split>`` to ``out/<split>``,
    replacing what was there, only once every split is whole: a run stopped
    while collecting leaves the earlier store as it was."""
    import shutil

    old = out / f".replaced-{os.getpid()}"
    old.mkdir(parents=True, exist_ok=True)
    for split in splits:
        if (out / split).exists():
            os.replace(out / split, old / split)
        os.replace(staging / split, out / split)
    shutil.rmtree(old, ignore_errors=True)
    shutil.rmtree(staging, ignore_errors=True)


def check_append(folder: str | Path, config: dict[str, Any]) -> dict[str, Any]:
    """The manifest of the store in ``folder`` that ``config`` may be appended
    to: every setting but the rounds and the collection id must match.

    Raises:
      ValueError: naming the manifest and the settings that differ.
    """
    old = read_manifest(folder)
    # Through JSON, as the manifest holds it (tuples become lists).
    mine = {k: v for k, v in json.loads(json.dumps(config)).items() if k not in APPENDED}
    theirs = {k: v for k, v in old["config"].items() if k not in APPENDED}
    if mine != theirs:
        differ = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
        raise ValueError(
            f"{Path(folder) / 'manifest.json'}: cannot append, the store was collected with other "
            f"settings ({', '.join(differ)}); collect into a new folder"
        )
    return old


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """The manifest of a store, checked for format and version.

    Raises:
      ValueError: naming the manifest when it is missing, malformed, of
        another format or of an older version (re-collect).
    """
    path = Path(folder) / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: cannot read the store's manifest ({err}); re-collect the store") from err
    except OSError as err:
        raise unreadable(path, err) from err
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        got = manifest.get("format") if isinstance(manifest, dict) else None
        raise ValueError(f"{path}: not an ovgjax OVG store (format={got!r})")
    if manifest.get("version") != VERSION:
        raise ValueError(
            f"{path}: store version {manifest.get('version')!r}, this ovgjax reads version {VERSION} "
            "(version 1 stores hid every placeholder value a later write replaced, so their snapshots leak "
            "the future; version 2 stores hold the earlier pixel-area features and no houses); re-collect it "
            "with `ovgjax generate ovgs`"
        )
    for key, kind, what in (("shards", list, "a list"), ("config", dict, "an object")):
        if key not in manifest:
            raise ValueError(f"{path}: the manifest has no {key!r} entry; re-collect the store")
        if not isinstance(manifest[key], kind):
            raise ValueError(f"{path}: the manifest's {key!r} must be {what}; re-collect the store")
    for i, entry in enumerate(manifest["shards"]):
        if not isinstance(entry, dict):
            raise ValueError(f"{path}: shard entry {i} is not an object; re-collect the store")
        kinds = {"file": str, "sha256": str, "trajectories": int, "snapshots": int}
        wrong = [k for k, t in kinds.items() if k in entry and not isinstance(entry[k], t)]
        if wrong:
            raise ValueError(
                f"{path}: shard entry {i} has {', '.join(f'{k}={entry[k]!r}' for k in wrong)} (file and sha256 "
                "are text, the counts integers); re-collect the store"
            )
        if "file" in entry and (Path(entry["file"]).name != entry["file"] or not entry["file"]):
            raise ValueError(f"{path}: shard entry {i} names {entry['file']!r}, not a file of the store's folder")
    return manifest


def load_store(folder: str | Path) -> tuple[TrajectoryStore, dict[str, Any]]:
    """Read and verify a store: (the shards concatenated, the manifest).

    Raises:
      ValueError: naming the manifest or shard that is missing, malformed or
        fails its checksum.
    """
    folder = Path(folder)
    path = folder / "manifest.json"
    manifest = read_manifest(folder)
    parts = []
    for entry in manifest["shards"]:
        missing = [k for k in ("file", "sha256", "trajectories", "snapshots") if k not in entry]
        if missing:
            raise ValueError(f"{path}: a shard entry lacks {', '.join(missing)}; re-collect the store")
        shard = folder / entry["file"]
        if not shard.is_file():
            raise ValueError(f"{shard}: shard listed in the manifest is missing; re-collect the store")
        try:
            digest = _sha256(shard)
        except OSError as err:
            raise unreadable(shard, err) from err
        if digest != entry["sha256"]:
            raise ValueError(f"{shard}: checksum mismatch (the file is damaged or was changed); re-collect the store")
        data = read_npz(shard, "re-collect the store")
        absent = [f for f in TrajectoryStore._fields if f not in data]
        if absent:
            raise ValueError(f"{shard}: the shard lacks {', '.join(absent)}; re-collect the store")
        part = TrajectoryStore(**{f: data[f] for f in TrajectoryStore._fields})
        bad = [f for f in ("values", "pos", "edges", "table") if not np.isfinite(getattr(part, f)).all()]
        if bad:
            raise ValueError(
                f"{shard}: {', '.join(bad)} hold NaN or infinite numbers (the store was damaged or written by a "
                "faulty collection); re-collect the store"
            )
        if (part.pos.shape[0], part.snapshots.shape[0]) != (entry["trajectories"], entry["snapshots"]):
            raise ValueError(
                f"{shard}: holds {part.pos.shape[0]} trajectories / {part.snapshots.shape[0]} "
                f"snapshots, the manifest says {entry['trajectories']} / {entry['snapshots']}"
            )
        parts.append(part)
    if not parts:
        raise ValueError(f"{path}: the store holds no shard")
    for key in ("trajectories", "snapshots"):
        listed = sum(int(e[key]) for e in manifest["shards"])
        if manifest.get(key) != listed:
            raise ValueError(
                f"{path}: the manifest counts {manifest.get(key)!r} {key}, its shards {listed}; re-collect the store"
            )
    return concat(parts), manifest


__all__ = [
    "VERSION",
    "check_append",
    "load_store",
    "nbytes",
    "read_manifest",
    "save_store",
    "write_manifest",
    "write_shard",
]
