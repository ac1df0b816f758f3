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

FORMAT = "ovgjax-ovg-store"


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
    tmp = folder / (name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **{k: np.asarray(v) for k, v in store._asdict().items()})
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, folder / name)
    return {"file": name, "sha256": _sha256(folder / name), "bytes": (folder / name).stat().st_size,
            "trajectories": int(store.pos.shape[0]), "snapshots": int(store.snapshots.shape[0])}


def write_manifest(folder: Path, shards: list[dict[str, Any]], config: dict[str, Any],
                   naive_bytes_per_snapshot: int) -> Path:
    snapshots = sum(s["snapshots"] for s in shards)
    on_disk = sum(s["bytes"] for s in shards)
    doc = {"format": FORMAT, "version": 1, "shards": shards, "trajectories": sum(s["trajectories"] for s in shards),
           "snapshots": snapshots, "bytes_on_disk": on_disk,
           "bytes_per_snapshot": on_disk / max(snapshots, 1),
           "naive_bytes_per_snapshot": naive_bytes_per_snapshot, "config": config}
    tmp = folder / "manifest.json.tmp"
    tmp.write_text(json.dumps(doc, indent=1))
    os.replace(tmp, folder / "manifest.json")
    return folder / "manifest.json"


def save_store(folder: str | Path, stores: list[TrajectoryStore], config: dict[str, Any]) -> dict[str, Any]:
    """Write ``stores`` as shards plus the manifest; returns the manifest."""
    folder = Path(folder)
    entries = [write_shard(folder, i, s) for i, s in enumerate(stores)]
    naive = naive_snapshot_bytes(stores[0]) if stores else 0
    write_manifest(folder, entries, config, naive)
    return json.loads((folder / "manifest.json").read_text())


def load_store(folder: str | Path) -> tuple[TrajectoryStore, dict[str, Any]]:
    """Read and verify a store: (the shards concatenated, the manifest).

    Raises:
      ValueError: naming the manifest or shard that is missing, malformed or
        fails its checksum.
    """
    folder = Path(folder)
    path = folder / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: cannot read the store's manifest ({err})") from err
    if manifest.get("format") != FORMAT:
        raise ValueError(f"{path}: not an ovgjax OVG store (format={manifest.get('format')!r})")
    parts = []
    for entry in manifest["shards"]:
        shard = folder / entry["file"]
        if not shard.is_file():
            raise ValueError(f"{shard}: shard listed in the manifest is missing")
        if _sha256(shard) != entry["sha256"]:
            raise ValueError(f"{shard}: checksum mismatch (the file is damaged or was changed)")
        with np.load(shard) as data:
            parts.append(TrajectoryStore(**{f: data[f] for f in TrajectoryStore._fields}))
    if not parts:
        raise ValueError(f"{path}: the store holds no shard")
    return concat(parts), manifest


__all__ = ["load_store", "nbytes", "save_store", "write_manifest", "write_shard"]
