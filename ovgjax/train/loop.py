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
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.dataset.snapshots import TrajectoryStore
from ovgjax.model.ovgnet import loss
from ovgjax.perception.features import GoalTables
from ovgjax.progress import Progress
from ovgjax.train.metrics import ovgnet_metrics, summarise
from ovgjax.train.trainer import Hyper, TrainConfig, TrainState, init_state, make_train_chunk, predict

CHECKPOINT = "checkpoint.npz"


def save_checkpoint(path: str | Path, state: TrainState) -> Path:
    """Write ``state`` atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    leaves = jax.tree_util.tree_leaves(state._replace(key=jax.random.key_data(state.key)))
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **{f"leaf{i:04d}": np.asarray(x) for i, x in enumerate(leaves)})
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | Path, like: TrainState) -> TrainState:
    """Read a checkpoint into the structure of ``like`` (same config).

    Raises:
      ValueError: naming the file when it does not match the structure.
    """
    path = Path(path)
    template = like._replace(key=jax.random.key_data(like.key))
    leaves, treedef = jax.tree_util.tree_flatten(template)
    with np.load(path) as data:
        stored = [data[f"leaf{i:04d}"] for i in range(len(data.files))]
    if len(stored) != len(leaves) or any(a.shape != np.shape(b) for a, b in zip(stored, leaves)):
        raise ValueError(f"{path}: checkpoint does not match this model/optimizer configuration")
    state = jax.tree_util.tree_unflatten(treedef, [jnp.asarray(x) for x in stored])
    return state._replace(key=jax.random.wrap_key_data(state.key))


def evaluate(params, cfg: TrainConfig, store: TrajectoryStore, goals: GoalTables, hyper: Hyper,
             batch: int = 256) -> dict[str, float]:
    """Validation loss and NRS / ESA / MDT over every snapshot of ``store``."""
    n = store.snapshots.shape[0]
    totals, parts = [], []
    for s in range(0, n, batch):
        idx = jnp.arange(s, min(s + batch, n))
        v_hat, v, b = predict(params, cfg, store, goals, idx)
        totals.append((float(loss(v_hat, v, b.edges, b.valid, hyper.alpha, hyper.beta).total), len(idx)))
        parts.append(ovgnet_metrics(v_hat, v, b))
    merged = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *parts)
    out = summarise(merged)
    out["loss"] = sum(t * k for t, k in totals) / max(n, 1)
    return out


def fit(cfg: TrainConfig, hyper: Hyper, store: TrajectoryStore, goals: GoalTables, out_dir: str | Path,
        chunk_steps: int = 100, checkpoint_every: int = 1, val_store: TrajectoryStore | None = None,
        seed: int = 0, quiet: bool = False, max_chunks: int | None = None, mesh=None) -> tuple[TrainState, dict]:
    """Train for ``cfg.total_steps`` steps (resuming from ``out_dir`` if it holds a checkpoint).

    ``max_chunks`` ends this call after that many chunks (a time-sliced run:
    call again on the same folder to go on); ``mesh`` splits each batch over
    its devices (``ovgjax.train.data_mesh``).

    Returns:
      (final state, summary dict with the last metrics and why it stopped).
    """
    if cfg.total_steps % chunk_steps:
        raise ValueError(f"total_steps={cfg.total_steps} must be a multiple of chunk_steps={chunk_steps}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    state = init_state(jax.random.key(seed), cfg, hyper)
    ckpt = out / CHECKPOINT
    if ckpt.is_file():
        state = load_checkpoint(ckpt, state)
    chunk = jax.jit(make_train_chunk(cfg, goals, chunk_steps, mesh))
    n_chunks = cfg.total_steps // chunk_steps
    done = int(state.step) // chunk_steps
    bar = None if quiet else Progress(n_chunks, "train")
    summary = {"stopped": "finished", "step": int(state.step)}
    last = n_chunks if max_chunks is None else min(n_chunks, done + max_chunks)
    with open(out / "metrics.jsonl", "a") as log:
        for k in range(done, last):
            t0 = time.perf_counter()
            new, m = chunk(state, hyper, store)
            m = jax.device_get(m)
            dt = time.perf_counter() - t0
            if not np.all(m.finite):
                summary = {"stopped": f"non-finite loss in the chunk ending at step {int(new.step)}",
                           "step": int(state.step)}
                break
            state = new
            row = {"step": int(state.step), "loss": float(np.mean(m.loss)), "l2": float(np.mean(m.l2)),
                   "adj": float(np.mean(m.adj)), "graphs_per_s": chunk_steps * cfg.batch_size / dt}
            if val_store is not None:
                row["val"] = evaluate(state.params, cfg, val_store, goals, hyper)
            log.write(json.dumps(row) + "\n")
            log.flush()
            if (k + 1) % checkpoint_every == 0 or k + 1 == last:
                save_checkpoint(ckpt, state)
            summary = {"stopped": "finished" if k + 1 == n_chunks else "paused", **row}
            if bar:
                bar.update(k + 1, f"loss {row['loss']:.4f} {row['graphs_per_s']:.0f} graphs/s")
    if bar:
        bar.close()
    return state, summary
