"""The host side of training: chunks of jitted steps, checkpoints, logs.

``fit`` runs ``total_steps`` optimisation steps as jitted chunks of
``chunk_steps`` (each a ``lax.scan``), prints a progress bar with the loss and
throughput, appends one JSON line of metrics per chunk to
``<out>/metrics.jsonl``, validates on held-out snapshots, and writes a
checkpoint every ``checkpoint_every`` chunks. Checkpoints are written to a
temporary file and renamed, so a crash never leaves a half-written one; a run
started on a folder that holds one resumes from it and ends with the same
parameters as a run that was never interrupted. A chunk with a non-finite
step stops the run; the last good checkpoint stays.

With a selection store (snapshots of training houses that the batches never
draw, ``ovgjax.dataset.split_houses``), every chunk is also scored there and
the parameters of the chunk with the best selection NRS are kept
(``best.npz``, written as the checkpoint is); with ``patience`` the run ends
once that many chunks in a row bring no better one (early stopping). The
validation houses are never used to choose anything.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.dataset.collect import POLICIES
from ovgjax.dataset.snapshots import TrajectoryStore, fitted, snapshot_batch
from ovgjax.files import read_npz, write_atomic, write_npz
from ovgjax.ovg.ranking import RULES
from ovgjax.perception.features import GoalTables
from ovgjax.progress import Progress
from ovgjax.train.metrics import ovgnet_metrics, random_nrs, rule_metrics, summarise
from ovgjax.train.trainer import Hyper, TrainConfig, TrainState, init_state, loss_mask, make_train_chunk, predict
from ovgjax.viz.charts import line_panels

CHECKPOINT = "checkpoint.npz"
BEST = "best.npz"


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
    return _state_of(_read_checkpoint(path), like, path)


def _read_checkpoint(path: str | Path) -> dict[str, np.ndarray]:
    return read_npz(path, "delete it or pass --fresh to start the run over")


def _state_of(data: dict[str, np.ndarray], like: TrainState, path: str | Path) -> TrainState:
    """The state held by the arrays of a checkpoint read from ``path``, in the structure of ``like``."""
    template = like._replace(key=jax.random.key_data(like.key))
    mismatch = f"{path}: checkpoint does not match this model/optimizer configuration; pass --fresh"
    state = jax.tree_util.tree_map(jnp.asarray, _tree_of(data, template, mismatch))
    return state._replace(key=jax.random.wrap_key_data(state.key))


def _run_of(data: dict[str, np.ndarray]) -> dict | None:
    """The run configuration stored in a checkpoint's arrays (None for one written without)."""
    return json.loads(str(data["run"])) if "run" in data else None


def run_identity(cfg: TrainConfig, hyper: Hyper, chunk_steps: int, seeds: list[int], extra: dict | None) -> dict:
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


def _trim_log(path: Path, step: int) -> dict | None:
    """Drop the rows of ``path`` past ``step`` (written before a kill, before
    their checkpoint) so a resumed run neither repeats nor loses one; returns
    the last row kept."""
    if not path.is_file():
        return None
    rows = read_log(path)
    kept = [r for r in rows if r.get("step", 0) <= step]
    if len(kept) != len(rows):
        write_atomic(path, "".join(json.dumps(r) + "\n" for r in kept))
    return kept[-1] if kept else None


def _padded(idx: np.ndarray, size: int) -> jax.Array:
    """int32[size]: ``idx`` padded with its last entry, so that every batch
    of a pass has one shape and the pass compiles once."""
    return jnp.asarray(np.concatenate([idx, np.full(size - len(idx), idx[-1])]), jnp.int32)


@partial(jax.jit, static_argnums=2)
def _value_sums(store: TrajectoryStore, goals: GoalTables, keep_unlabelled: bool, idx: jax.Array) -> jax.Array:
    """float32[B, 2]: each snapshot's sum of fitted values and their count."""
    snap = snapshot_batch(store, idx, goals)
    mask = fitted(snap, keep_unlabelled)
    return jnp.stack([jnp.where(mask, snap.labels, 0).sum(-1), mask.sum(-1)], -1)


def mean_value(
    store: TrajectoryStore, goals: GoalTables, max_snapshots: int = 4096, keep_unlabelled: bool = False
) -> float:
    """The mean object value of the fitted nodes of ``store``'s snapshots (of
    an evenly spaced subset of at most ``max_snapshots``): the prediction of
    a constant model fitted to them."""
    n = store.snapshots.shape[0]
    idx = np.unique(np.linspace(0, n - 1, min(n, max_snapshots)).astype(np.int64))
    size = max(1, min(256, len(idx)))
    total = np.zeros(2)
    for s in range(0, len(idx), size):
        part = idx[s : s + size]
        total += np.asarray(_value_sums(store, goals, keep_unlabelled, _padded(part, size)), np.float64)[
            : len(part)
        ].sum(0)
    return total[0] / max(total[1], 1.0)


@partial(jax.jit, static_argnums=1)
def _evaluate_batch(params, cfg: TrainConfig, store: TrajectoryStore, goals: GoalTables, idx: jax.Array, key):
    """Everything :func:`evaluate` reads from the snapshots ``idx``, per
    snapshot: the loss's seven sums float32[B, 7], OVGNet's metrics, a
    random pick's expected NRS, each rule's metrics and the source."""
    v_hat, snap = predict(params, cfg, store, goals, idx)
    b, v, mask = snap.graphs, snap.labels, loss_mask(cfg, snap)
    real = (b.edges > 0) & mask[..., :, None] & mask[..., None, :]
    dv = v[..., :, None] - v[..., None, :]
    dh = v_hat[..., :, None] - v_hat[..., None, :]
    sums = jnp.stack(
        [
            jnp.where(mask, (v_hat - v) ** 2, 0).sum(-1),
            mask.sum(-1),
            jnp.where(mask, v, 0).sum(-1),
            jnp.where(mask, v**2, 0).sum(-1),
            jnp.where(real, (dv - dh) ** 2, 0).sum((-2, -1)),
            real.sum((-2, -1)),
            jnp.where(real, dv**2, 0).sum((-2, -1)),
        ],
        -1,
    )
    rules = rule_metrics(snap, key, cfg.keep_unlabelled)
    return sums, ovgnet_metrics(v_hat, v, b, mask), random_nrs(b, v, mask), rules, snap.source


def evaluate(
    params,
    cfg: TrainConfig,
    store: TrajectoryStore,
    goals: GoalTables,
    hyper: Hyper,
    batch: int = 256,
    constant: float | None = None,
) -> dict[str, float]:
    """Validation loss and NRS / ESA / MDT over every snapshot of ``store``,
    with the baselines a model must beat: ``const_loss``, the loss of the
    constant prediction ``constant`` (default: the mean value of ``store``'s
    own fitted nodes, the best constant), ``random_nrs``, a random
    candidate's expected NRS, and ``rules``, the metrics of every
    feature-free rule (``ovgjax.ovg.ranking``) on the same snapshots, with
    ``best_rule_nrs`` the best of them. Losses are means over every fitted
    node (``TrainConfig.keep_unlabelled``) and the real edges between them;
    a constant c scores alpha * mean (c - v)^2 plus beta * the mean squared
    value difference across edges."""
    n = store.snapshots.shape[0]
    size = max(1, min(batch, n))
    parts, sums = [], np.zeros(7)  # err2, nodes, v, v2, adj err2, edges, dv2
    rand, rules, sources = [], {r: [] for r in RULES}, []
    for s in range(0, n, size):
        k = min(size, n - s)
        out = _evaluate_batch(params, cfg, store, goals, _padded(np.arange(s, s + k), size), jax.random.key(s))
        got = jax.device_get(jax.tree_util.tree_map(lambda x: x[:k], out))  # one transfer a batch
        batch_sums, metrics, batch_rand, batch_rules, source = got
        sums += np.asarray(batch_sums, np.float64).sum(0)
        parts.append(metrics)
        rand.append(np.asarray(batch_rand))
        sources.append(np.asarray(source))
        for name, m in batch_rules.items():
            rules[name].append(m)
    cat = lambda ms: jax.tree_util.tree_map(lambda *x: np.concatenate(x), *ms)
    merged = cat(parts)
    out = summarise(merged)
    out["rules"] = {name: summarise(cat(ms)) for name, ms in rules.items()}
    out["best_rule_nrs"] = max(r["nrs"] for r in out["rules"].values())
    # The same metrics on the snapshots of each collecting policy (oracle paths, the agents' own graphs).
    source = np.concatenate(sources)
    pick = lambda m, k: jax.tree_util.tree_map(lambda x: x[source == k], m)
    out["by_source"] = {}
    for k in np.unique(source):
        name = POLICIES[int(k)] if 0 <= k < len(POLICIES) else str(int(k))
        part = summarise(pick(merged, k))
        part["rules"] = {r: summarise(pick(cat(ms), k)) for r, ms in rules.items()}
        part["best_rule_nrs"] = max(r["nrs"] for r in part["rules"].values())
        out["by_source"][name] = part
    err2, nodes, v1, v2, adj, edges, dv2 = sums
    nodes, edges = max(nodes, 1.0), max(edges, 1.0)
    alpha, beta = float(hyper.alpha), float(hyper.beta)
    out["loss"] = alpha * err2 / nodes + beta * adj / edges
    c = v1 / nodes if constant is None else constant
    out["const_loss"] = alpha * (v2 / nodes - 2 * c * v1 / nodes + c * c) + beta * dv2 / edges
    out["constant"] = c
    rand, has = np.concatenate(rand), np.asarray(merged.has_candidate)
    out["random_nrs"] = float(rand[has].mean()) if has.any() else 0.0
    return out


class BestChunk(NamedTuple):
    """The best chunk of a seed on the selection houses so far: its selection
    NRS, the step it ended at, and its log row."""

    nrs: float
    step: int
    row: dict


def _keep_best(best_params, params, improved: np.ndarray, many: bool):
    """The kept parameters with those of the ``improved`` seeds replaced by ``params``."""
    if best_params is None or not many:
        return jax.device_get(params)
    pick = jnp.asarray(improved)
    return jax.device_get(
        jax.tree_util.tree_map(
            lambda new, old: jnp.where(pick.reshape((-1,) + (1,) * (new.ndim - 1)), new, old), params, best_params
        )
    )


def _write_best(path: Path, params, best: list) -> None:
    arrays = _leaf_arrays(params)
    arrays["best"] = np.asarray(json.dumps([None if b is None else list(b) for b in best]))
    write_npz(path, arrays)


def _read_best(path: Path, like, seeds: int):
    """(best per seed, parameters) from ``best.npz`` in the structure of ``like``."""
    data = read_npz(path, "delete it or pass --fresh to start the run over")
    mismatch = f"{path}: the kept best parameters do not match this run; pass --fresh"
    params = _tree_of(data, like, mismatch)
    if "best" not in data:
        raise ValueError(mismatch)
    best = [None if b is None else BestChunk(*b) for b in json.loads(str(data["best"]))]
    if len(best) != seeds:
        raise ValueError(f"{path}: kept for {len(best)} seeds, this run has {seeds}; pass --fresh")
    return best, params


def fit(
    cfg: TrainConfig,
    hyper: Hyper,
    store: TrajectoryStore,
    goals: GoalTables,
    out_dir: str | Path,
    chunk_steps: int = 100,
    checkpoint_every: int = 1,
    val_store: TrajectoryStore | None = None,
    seed: int | Sequence[int] = 0,
    quiet: bool = False,
    max_chunks: int | None = None,
    mesh=None,
    identity: dict | None = None,
    fresh: bool = False,
    select_store: TrajectoryStore | None = None,
    patience: int | None = None,
) -> tuple[TrainState, dict]:
    """Train for ``cfg.total_steps`` steps (resuming from ``out_dir`` if it holds a checkpoint).

    A run resumes only itself: the checkpoint records the run's configuration
    (:func:`run_identity` of the arguments plus ``identity``, e.g. the data's
    checksums), and resuming with anything different raises a ``ValueError``
    that lists the differences. ``fresh`` deletes the folder's checkpoint and
    logs first. A run found finished returns at once with ``stopped`` =
    "already finished" and changes nothing.

    ``seed`` a sequence of seeds trains one model per seed in one compiled
    program (``jax.vmap`` over the stacked states; each seed starts from the
    parameters and draws the batches of its run alone); each seed's log then
    goes to ``out_dir/seed-<s>/metrics.jsonl`` and the returned state is
    stacked along axis 0. ``max_chunks`` ends this call after that many
    chunks (a time-sliced run: call again on the same folder to go on);
    ``mesh`` splits each batch over its devices (``ovgjax.train.data_mesh``;
    one seed only). ``select_store`` and ``patience``: model selection and
    early stopping (module doc).

    Returns:
      (final state, summary dict with the last metrics and why it stopped;
      with several seeds, ``runs`` holds each seed's metrics). After a
      non-finite chunk the state and metrics are the last good ones. With a
      selection store the summary's metrics are those of each seed's best
      chunk, ``best_step`` names it, and ``summary["best_params"]`` holds the
      parameters to keep (stacked like the state's).
    """
    if cfg.total_steps % chunk_steps:
        raise ValueError(f"total_steps={cfg.total_steps} must be a multiple of chunk_steps={chunk_steps}")
    many = not isinstance(seed, int)
    seeds = [int(s) for s in seed] if many else [seed]
    if many and (not seeds or len(set(seeds)) != len(seeds)):
        raise ValueError(f"seeds must be distinct and at least one, got {seeds}")
    if many and mesh is not None:
        raise ValueError("several seeds and a device mesh together are not supported: train the seeds one by one")
    out = Path(out_dir)
    folders = [out / f"seed-{s}" for s in seeds] if many else [out]
    ckpt = out / CHECKPOINT
    run = run_identity(cfg, hyper, chunk_steps, seeds if many else seeds[0], identity)
    best_file = out / BEST
    if fresh:
        for f in [ckpt, best_file, *(f / "metrics.jsonl" for f in folders)]:
            f.unlink(missing_ok=True)
    saved = _read_checkpoint(ckpt) if ckpt.is_file() else None  # read once: its run, then its state
    if saved is not None:
        stored = _run_of(saved)
        if stored != run:
            differ = _differences(stored, run) if stored is not None else ["the checkpoint records no configuration"]
            raise ValueError(
                f"{ckpt}: this folder holds a run with another configuration ({'; '.join(differ[:6])}"
                f"{'; ...' if len(differ) > 6 else ''}); pass --fresh to start over there, or --out for a new folder"
            )
    for f in folders:
        f.mkdir(parents=True, exist_ok=True)
    if many:
        keys = jax.vmap(jax.random.key)(jnp.asarray(seeds))
        state = jax.vmap(lambda k: init_state(k, cfg, hyper))(keys)
        chunk = jax.jit(jax.vmap(make_train_chunk(cfg, goals, chunk_steps), in_axes=(0, None, None)))
    else:
        state = init_state(jax.random.key(seed), cfg, hyper)
        chunk = jax.jit(make_train_chunk(cfg, goals, chunk_steps, mesh))
    if saved is not None:
        state = _state_of(saved, state, ckpt)
    # The best chunk on the selection houses so far, per seed (BestChunk), and its parameters.
    best, best_params = [None] * len(seeds), None
    if select_store is not None and best_file.is_file() and saved is not None:
        best, best_params = _read_best(best_file, state.params, len(seeds))
    step_of = lambda st: int(np.max(np.asarray(st.step)))
    n_chunks = cfg.total_steps // chunk_steps
    done = step_of(state) // chunk_steps
    rows = [_trim_log(f / "metrics.jsonl", step_of(state)) for f in folders]
    stale = lambda: (
        bool(patience) and all(b is not None and step_of(state) - b.step >= patience * chunk_steps for b in best)
    )
    if done >= n_chunks or stale():
        return state, {"stopped": "already finished", "step": step_of(state)}

    def summarise_run(stopped):
        kept = rows if select_store is None else [b.row if b else r for b, r in zip(best, rows)]
        extra = lambda i: {} if select_store is None or not best[i] else {"best_step": best[i].step}
        if not many:
            doc = {**(kept[0] or {}), "stopped": stopped, "step": step_of(state), **extra(0)}
        else:
            runs = [
                {**(r or {}), "seed": s, "step": step_of(state), **extra(i)}
                for i, (s, r) in enumerate(zip(seeds, kept))
            ]
            doc = {"stopped": stopped, "step": step_of(state), "runs": runs}
        if select_store is not None:
            doc["best_params"] = best_params if best_params is not None else state.params
        return doc

    # The constant baseline of validation is fitted to the training set.
    constant = None if val_store is None else mean_value(store, goals, keep_unlabelled=cfg.keep_unlabelled)
    bar = None
    if not quiet:
        bar = Progress(n_chunks, "train" if not many else f"train {len(seeds)} seeds", start=done)
    summary = summarise_run("paused")
    last = n_chunks if max_chunks is None else min(n_chunks, done + max_chunks)
    logs = [open(f / "metrics.jsonl", "a") for f in folders]
    try:
        for k in range(done, last):
            t0 = time.perf_counter()
            new, m = chunk(state, hyper, store)
            m = jax.device_get(m)
            dt = time.perf_counter() - t0
            finite = np.asarray(m.finite).reshape(len(seeds), -1).all(axis=1)
            if not finite.all():
                which = "" if not many else f" (seed {', '.join(str(s) for s, ok in zip(seeds, finite) if not ok)})"
                summary = summarise_run(f"non-finite loss in the chunk ending at step {step_of(new)}{which}")
                break
            new_rows, improved = [], np.zeros(len(seeds), bool)
            for i in range(len(seeds)):
                pick = (lambda x, i=i: x[i]) if many else (lambda x: x)
                mi = jax.tree_util.tree_map(pick, m)
                row = {
                    "step": step_of(new),
                    "loss": float(np.mean(mi.loss)),
                    "l2": float(np.mean(mi.l2)),
                    "adj": float(np.mean(mi.adj)),
                    "rank": float(np.mean(mi.rank)),
                    "graphs_per_s": len(seeds) * chunk_steps * cfg.batch_size / dt,
                }
                params = jax.tree_util.tree_map(pick, new.params)
                if val_store is not None:
                    row["val"] = evaluate(params, cfg, val_store, goals, hyper, constant=constant)
                if select_store is not None:
                    row["select"] = evaluate(params, cfg, select_store, goals, hyper, constant=constant)
                new_rows.append(row)
            # A model whose predictions on held-out houses are not finite is no good one either.
            sick = [
                not all(np.isfinite(r.get(part, {}).get("loss", 0.0)) for part in ("val", "select")) for r in new_rows
            ]
            if any(sick):
                which = "" if not many else f" (seed {', '.join(str(s) for s, bad in zip(seeds, sick) if bad)})"
                summary = summarise_run(
                    f"non-finite validation loss after the chunk ending at step {step_of(new)}{which}"
                )
                break
            state = new
            for i, (log, row) in enumerate(zip(logs, new_rows)):
                if select_store is not None and (best[i] is None or row["select"]["nrs"] > best[i].nrs):
                    best[i], improved[i] = BestChunk(row["select"]["nrs"], row["step"], row), True
                log.write(json.dumps(row) + "\n")
                log.flush()
                rows[i] = row
            if improved.any():
                best_params = _keep_best(best_params, state.params, improved, many)
                _write_best(best_file, best_params, best)
            if (k + 1) % checkpoint_every == 0 or k + 1 == last:
                save_checkpoint(ckpt, state, run)
            if stale() and k + 1 < n_chunks:
                summary = summarise_run(f"early stop: {patience} chunks without a better selection NRS")
                if bar:
                    bar.update(k + 1, "early stop")
                break
            summary = summarise_run("finished" if k + 1 == n_chunks else "paused")
            if bar:
                losses = " ".join(f"{r['loss']:.4f}" for r in rows)
                bar.update(k + 1, f"loss {losses} {rows[0]['graphs_per_s']:.0f} graphs/s")
    finally:
        for log in logs:
            log.close()
        if bar:
            bar.close()
    learning_curve_png(out / LEARNING_CURVE, folders, seeds if many else None)
    return state, summary


LEARNING_CURVE = "learning_curve.png"


def learning_curve_png(path: Path, folders: list[Path], seeds: list[int] | None = None) -> Path | None:
    """The learning curves of a run folder as a PNG: training and validation
    loss against the validation loss of the constant fitted to the training
    values, and validation NRS against the best feature-free rule's and a
    random candidate's, one colour per seed (``seeds``: the seeds of
    ``folders``, None for a single run). Written from the logs, so a resumed
    run's PNG covers the whole run; None where no chunk has been logged."""
    logs = [read_log(f / "metrics.jsonl") for f in folders]
    if not any(logs):
        return None
    loss, nrs = [], []
    for i, rows in enumerate(logs):
        name = "" if seeds is None else f"seed {seeds[i]}: "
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
    return line_panels(path, f"learning curves: {path.parent.name}", panels)
