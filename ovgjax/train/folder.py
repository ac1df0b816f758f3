"""A training run's folder: the checkpoint, the best chunk's parameters, each
seed's log and learning curves, and the models published from it.

A run trains a stack of seeds (one seed is a stack of one). Its folder holds:

- ``checkpoint.npz``: the state and the run's configuration (:func:`run_identity`);
- ``best.npz``: each seed's best chunk on the selection houses and its parameters;
- ``metrics.jsonl``: one JSON row per chunk, per seed;
- ``learning_curve.png``: the logs drawn;
- ``model.json``, ``params.npz``, ``summary.json``: the published model, per seed.

With several seeds each seed's log and model sit in ``seed-<s>/`` and the
files hold the stack (axis 0); a run of one seed keeps them in the folder
itself, the seed's own state and model without a stack axis, as a single
model is stored everywhere else. Every file is written to a temporary and
renamed, so a crash never leaves a half-written one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.files import read_npz, write_atomic, write_npz
from ovgjax.train.trainer import Hyper, TrainConfig, TrainState
from ovgjax.viz.charts import line_panels

CHECKPOINT = "checkpoint.npz"
BEST = "best.npz"
LOG = "metrics.jsonl"
LEARNING_CURVE = "learning_curve.png"
PUBLISHED = ("model.json", "params.npz", "summary.json")
FRESH = "delete it or pass --fresh to start the run over"


def _leaf_arrays(tree) -> dict[str, np.ndarray]:
    """A pytree's leaves as the arrays of an ``.npz`` (``leaf0000``, ...)."""
    return {f"leaf{i:04d}": np.asarray(x) for i, x in enumerate(jax.tree_util.tree_leaves(tree))}


def _tree_of(data: dict[str, np.ndarray], like, mismatch: str):
    """The pytree of ``like``'s structure held by the ``leaf*`` arrays of an
    ``.npz`` (numpy leaves); ValueError(``mismatch``) where their number or
    shapes differ from ``like``'s."""
    leaves, treedef = jax.tree_util.tree_flatten(like)
    stored = [data[f"leaf{i:04d}"] for i in range(sum(k.startswith("leaf") for k in data))]
    if len(stored) != len(leaves) or any(a.shape != np.shape(b) for a, b in zip(stored, leaves)):
        raise ValueError(mismatch)
    return jax.tree_util.tree_unflatten(treedef, stored)


def save_checkpoint(path: str | Path, state: TrainState, run: dict | None = None) -> Path:
    """Write ``state`` (and ``run``, the run's configuration, as JSON) atomically."""
    arrays = _leaf_arrays(state._replace(key=jax.random.key_data(state.key)))
    if run is not None:
        arrays["run"] = np.asarray(json.dumps(run, sort_keys=True))
    return write_npz(path, arrays)


def load_checkpoint(path: str | Path, like: TrainState) -> TrainState:
    """Read a checkpoint into the structure of ``like`` (same config).

    Raises:
      ValueError: naming the file when it is damaged or does not match the structure.
    """
    return _state_of(read_npz(path, FRESH), like, path)


def _state_of(data: dict[str, np.ndarray], like: TrainState, path: str | Path) -> TrainState:
    """The state held by the arrays of a checkpoint read from ``path``, in the structure of ``like``."""
    template = like._replace(key=jax.random.key_data(like.key))
    mismatch = f"{path}: checkpoint does not match this model/optimizer configuration; pass --fresh"
    state = jax.tree_util.tree_map(jnp.asarray, _tree_of(data, template, mismatch))
    return state._replace(key=jax.random.wrap_key_data(state.key))


def run_identity(cfg: TrainConfig, hyper: Hyper, chunk_steps: int, seeds: int | list[int], extra: dict | None) -> dict:
    """Everything that makes a run this run, as JSON holds it: model, loss and
    optimiser settings, schedule, chunking, seeds and ``extra`` (the caller's
    data identity)."""
    doc = {
        "train": dataclasses.asdict(cfg),
        "hyper": {k: float(v) for k, v in hyper._asdict().items()},
        "chunk_steps": chunk_steps,
        "seeds": seeds,
        **(extra or {}),
    }
    return json.loads(json.dumps(doc, sort_keys=True))


def _differences(old, new, prefix: str = "") -> list[str]:
    """'key: old -> new' for every leaf where two JSON documents differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        return [d for k in sorted(set(old) | set(new)) for d in _differences(old.get(k), new.get(k), f"{prefix}{k}.")]
    return [] if old == new else [f"{prefix.rstrip('.')}: {old!r} -> {new!r}"]


def read_log(path: Path) -> list[dict]:
    """The rows of a ``metrics.jsonl`` (none where it is missing); ValueError
    naming the file and line where one is not a metrics row."""
    if not path.is_file():
        return []
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as err:
            raise ValueError(
                f"{path}:{n}: not a JSON line ({err}); the log is damaged: pass --fresh to start the run over"
            ) from None
        if not isinstance(row, dict) or not isinstance(row.get("step", 0), int):
            raise ValueError(f"{path}:{n}: not a metrics row (an object with an integer step); pass --fresh")
        rows.append(row)
    return rows


class BestChunk(NamedTuple):
    """The best chunk of a seed on the selection houses so far: its selection
    NRS, the step it ended at, and its log row."""

    nrs: float
    step: int
    row: dict


def member(tree, i: int = 0):
    """Member ``i`` of a stacked pytree."""
    return jax.tree_util.tree_map(lambda x: x[i], tree)


def stack_of_one(tree):
    """A pytree as a stack of one (a leading axis of length 1)."""
    return jax.tree_util.tree_map(lambda x: x[None], tree)


@dataclass(frozen=True)
class RunFolder:
    """The files of one training run of ``seeds`` (module doc).

    Attributes:
      root: the run's folder.
      seeds: the seeds trained side by side, in stack order.
      several: True where the run was asked for a list of seeds (each seed
        in ``seed-<s>/``, the files stacked), even a list of one.
    """

    root: Path
    seeds: tuple[int, ...]
    several: bool

    @classmethod
    def of(cls, root: str | Path, seed: int | Sequence[int]) -> RunFolder:
        """The folder of a run of one ``seed`` (an int) or of a list of seeds."""
        several = not isinstance(seed, int)
        seeds = tuple(int(s) for s in seed) if several else (int(seed),)
        if not seeds or len(set(seeds)) != len(seeds):
            raise ValueError(f"seeds must be distinct and at least one, got {list(seeds)}")
        return cls(Path(root), seeds, several)

    @property
    def checkpoint(self) -> Path:
        return self.root / CHECKPOINT

    @property
    def best(self) -> Path:
        return self.root / BEST

    @property
    def seed_folders(self) -> list[Path]:
        """Where each seed's log and model go, in stack order."""
        return [self.root / f"seed-{s}" for s in self.seeds] if self.several else [self.root]

    @property
    def logs(self) -> list[Path]:
        return [f / LOG for f in self.seed_folders]

    def seeds_named(self, flags: np.ndarray) -> str:
        """' (seed a, b)' naming the seeds where ``flags`` holds, for a run of several; '' for one."""
        return f" (seed {', '.join(str(s) for s, f in zip(self.seeds, flags) if f)})" if self.several else ""

    def identity(self, cfg: TrainConfig, hyper: Hyper, chunk_steps: int, extra: dict | None) -> dict:
        """:func:`run_identity` of this run's seeds."""
        return run_identity(cfg, hyper, chunk_steps, list(self.seeds) if self.several else self.seeds[0], extra)

    def as_saved(self, tree):
        """A stacked pytree as this run's files and results hold it: the stack
        for several seeds, the seed's own for one."""
        return tree if self.several else member(tree)

    def as_stack(self, tree):
        """The inverse of :meth:`as_saved`."""
        return tree if self.several else stack_of_one(tree)

    def clear(self) -> None:
        """Delete the checkpoint, the best parameters, the logs, the curves and
        every published model (of these seeds or any earlier ones), so that no
        earlier run's file outlives its checkpoint and looks current."""
        for f in [self.checkpoint, self.best, self.root / LEARNING_CURVE, *self.logs]:
            f.unlink(missing_ok=True)
        for folder in [self.root, *self.root.glob("seed-*")]:
            for name in PUBLISHED:
                (folder / name).unlink(missing_ok=True)

    def resume(self, identity: dict) -> dict[str, np.ndarray] | None:
        """The checkpoint's arrays, read once (None without one), after
        checking that it records the run ``identity``; makes the seed folders.

        Raises:
          ValueError: the checkpoint is damaged or records another run (its differences listed).
        """
        saved = read_npz(self.checkpoint, FRESH) if self.checkpoint.is_file() else None
        if saved is not None:
            stored = json.loads(str(saved["run"])) if "run" in saved else None
            if stored != identity:
                differ = _differences(stored, identity) if stored is not None else ["it records no configuration"]
                raise ValueError(
                    f"{self.checkpoint}: this folder holds a run with another configuration "
                    f"({'; '.join(differ[:6])}{'; ...' if len(differ) > 6 else ''}); "
                    "pass --fresh to start over there, or --out for a new folder"
                )
        for f in self.seed_folders:
            f.mkdir(parents=True, exist_ok=True)
        return saved

    def save_state(self, state: TrainState, identity: dict) -> Path:
        """Checkpoint the stacked ``state``."""
        return save_checkpoint(self.checkpoint, self.as_saved(state), identity)

    def state_of(self, saved: dict[str, np.ndarray], like: TrainState) -> TrainState:
        """The stacked state of the checkpoint arrays ``saved`` (from :meth:`resume`), shaped like ``like``."""
        return self.as_stack(_state_of(saved, self.as_saved(like), self.checkpoint))

    def save_best(self, params, best: list[BestChunk | None]) -> Path:
        """Keep the stacked ``params`` of each seed's ``best`` chunk."""
        arrays = _leaf_arrays(self.as_saved(params))
        arrays["best"] = np.asarray(json.dumps([None if b is None else list(b) for b in best]))
        return write_npz(self.best, arrays)

    def load_best(self, like) -> tuple[list[BestChunk | None], object]:
        """(best chunk per seed, their stacked parameters) from ``best.npz``, shaped like ``like``."""
        data = read_npz(self.best, FRESH)
        mismatch = f"{self.best}: the kept best parameters do not match this run; pass --fresh"
        params = _tree_of(data, self.as_saved(like), mismatch)
        if "best" not in data:
            raise ValueError(mismatch)
        best = [None if b is None else BestChunk(*b) for b in json.loads(str(data["best"]))]
        if len(best) != len(self.seeds):
            raise ValueError(f"{self.best}: kept for {len(best)} seeds, this run has {len(self.seeds)}; pass --fresh")
        return best, self.as_stack(params)

    def trim_logs(self, step: int) -> list[dict | None]:
        """Drop the log rows past ``step`` (written before a kill, before their
        checkpoint) so a resumed run neither repeats nor loses one; returns
        each seed's last row kept."""
        last = []
        for path in self.logs:
            rows = read_log(path)
            kept = [r for r in rows if r.get("step", 0) <= step]
            if len(kept) != len(rows):
                write_atomic(path, "".join(json.dumps(r) + "\n" for r in kept))
            last.append(kept[-1] if kept else None)
        return last

    @contextlib.contextmanager
    def appending(self) -> Iterator[list]:
        """Each seed's log, open for appending rows."""
        with contextlib.ExitStack() as files:
            yield [files.enter_context(open(path, "a")) for path in self.logs]

    def learning_curve(self) -> Path | None:
        """The run's learning curves as a PNG: training and validation loss
        against the validation loss of the constant fitted to the training
        values, and validation NRS against the best feature-free rule's and a
        random candidate's, one colour per seed. Drawn from the logs, so a
        resumed run's PNG covers the whole run; None where no chunk has been
        logged."""
        logs = [read_log(path) for path in self.logs]
        if not any(logs):
            return None
        loss, nrs = [], []
        for i, rows in enumerate(logs):
            name = f"seed {self.seeds[i]}: " if self.several else ""
            steps = [r["step"] for r in rows]
            loss.append((f"{name}training loss", steps, [r["loss"] for r in rows], i, False))
            val = [r.get("val") or {} for r in rows]
            if any(val):
                loss.append((f"{name}validation loss", steps, [v.get("loss", np.nan) for v in val], i, True))
                nrs.append((f"{name}validation NRS", steps, [v.get("nrs", np.nan) for v in val], i, False))
                if i == 0:  # the same validation snapshots for every seed
                    col = lambda key: [v.get(key, np.nan) for v in val]  # noqa: E731
                    loss.append(("constant's validation loss", steps, col("const_loss"), None, True))
                    nrs.append(("best feature-free rule", steps, col("best_rule_nrs"), None, True))
                    nrs.append(("random candidate", steps, col("random_nrs"), None, False))
        panels = [("loss (the paper's L2 + adjacency)", loss)] + ([("validation NRS", nrs)] if nrs else [])
        path = self.root / LEARNING_CURVE
        return line_panels(path, f"learning curves: {self.root.name}", panels)
