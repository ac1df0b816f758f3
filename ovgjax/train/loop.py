"""The host side of training: chunks of jitted steps, checkpoints, logs.

``fit`` runs ``total_steps`` optimisation steps as jitted chunks of
``chunk_steps`` (each a ``lax.scan``) for a stack of seeds, prints a progress
bar with the loss and throughput, logs one JSON line of metrics per chunk and
seed, validates on held-out snapshots, and writes a checkpoint every
``checkpoint_every`` chunks, all into the run's folder
(``ovgjax.train.folder.RunFolder``). A run started on a folder that holds a
checkpoint resumes from it and ends with the same parameters as a run that
was never interrupted. A chunk with a non-finite step stops the run; the last
good checkpoint stays.

With a selection store (snapshots of training houses that the batches never
draw, ``ovgjax.dataset.split_houses``), every chunk is also scored there and
the parameters of the chunk with the best selection NRS are kept
(``best.npz``, written as the checkpoint is); with ``patience`` the run ends
once that many chunks in a row bring no better one (early stopping). The
validation houses are never used to choose anything.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.dataset.snapshots import TrajectoryStore
from ovgjax.perception.features import GoalTables
from ovgjax.progress import Progress
from ovgjax.train.folder import BestChunk, RunFolder, member, stack_of_one
from ovgjax.train.trainer import Hyper, TrainConfig, TrainState, init_state, make_train_chunk
from ovgjax.train.validation import evaluate, mean_value


@dataclass(frozen=True)
class RunConfig:
    """One training run's settings beside the model's and the optimiser's.

    Attributes:
      train: the static training settings (model, batch, steps).
      hyper: the optimiser's hyperparameters.
      chunk_steps: steps a compiled chunk (logs and checkpoints between them).
      seeds: seeds trained side by side in one program (None: one run of ``seed``).
      seed: the one run's seed.
      mesh: a device mesh for data parallelism (None: one device).
      patience: with a select store, stop after this many chunks without a better one.
      fresh: delete the folder's checkpoint, logs and published models first.
    """

    train: TrainConfig
    hyper: Hyper
    chunk_steps: int = 100
    seeds: tuple[int, ...] | None = None
    seed: int = 0
    mesh: object = None
    patience: int | None = None
    fresh: bool = False

    def folder(self, out: str | Path) -> RunFolder:
        """The run folder ``out`` of this run's seed or seeds."""
        return RunFolder.of(out, self.seed if self.seeds is None else self.seeds)


def _step_of(state: TrainState) -> int:
    """The step a (stacked) state has reached."""
    return int(np.max(np.asarray(state.step)))


def _init_stack(cfg: TrainConfig, hyper: Hyper, seeds: tuple[int, ...]) -> TrainState:
    """The initial states of ``seeds``, stacked along axis 0."""
    if len(seeds) == 1:
        return stack_of_one(init_state(jax.random.key(seeds[0]), cfg, hyper))
    return jax.vmap(lambda k: init_state(k, cfg, hyper))(jax.vmap(jax.random.key)(jnp.asarray(seeds)))


def _chunk_program(cfg: TrainConfig, goals: GoalTables, chunk_steps: int, seeds: int, mesh):
    """The compiled chunk on a stack of ``seeds`` states: vmapped over several;
    on a stack of one, the single model's program run on its member, so one
    seed trains by the same program, bit for bit, whether asked for alone or
    as a list of one."""
    if seeds > 1:
        return jax.jit(jax.vmap(make_train_chunk(cfg, goals, chunk_steps), in_axes=(0, None, None)))
    chunk = jax.jit(make_train_chunk(cfg, goals, chunk_steps, mesh))
    return lambda state, hyper, store: stack_of_one(chunk(member(state), hyper, store))


@dataclass
class _Run:
    """What the host loop carries from chunk to chunk.

    Attributes:
      folder: the run's files.
      state: the stacked state.
      rows: each seed's last log row (None before its first).
      best: each seed's best chunk on the selection houses (None: no selection store, or none yet).
      best_params: the stacked parameters of the best chunks (None before the first).
      selecting: whether there is a selection store.
    """

    folder: RunFolder
    state: TrainState
    rows: list
    best: list
    best_params: object
    selecting: bool

    @property
    def step(self) -> int:
        return _step_of(self.state)

    def stale(self, patience: int | None, chunk_steps: int) -> bool:
        """Every seed's best chunk is ``patience`` chunks old or older."""
        return bool(patience) and all(b is not None and self.step - b.step >= patience * chunk_steps for b in self.best)

    def keep(self, rows: list[dict]) -> None:
        """Take each seed's new row; where its selection NRS is the best yet, keep its parameters."""
        improved = np.zeros(len(rows), bool)
        for i, row in enumerate(rows):
            if self.selecting and (self.best[i] is None or row["select"]["nrs"] > self.best[i].nrs):
                self.best[i], improved[i] = BestChunk(row["select"]["nrs"], row["step"], row), True
        self.rows = rows
        if improved.any():
            params = self.state.params
            if self.best_params is not None:
                pick = jnp.asarray(improved)
                put = lambda new, old: jnp.where(pick.reshape((-1,) + (1,) * (new.ndim - 1)), new, old)  # noqa: E731
                params = jax.tree_util.tree_map(put, params, self.best_params)
            self.best_params = jax.device_get(params)
            self.folder.save_best(self.best_params, self.best)

    def summary(self, stopped: str) -> dict:
        """The run's summary: the last (with a selection store, the best)
        metrics, the step and why it stopped; one entry of ``runs`` per seed
        for several."""
        picked = self.best if self.selecting else [None] * len(self.rows)
        kept = [b.row if b else r for b, r in zip(picked, self.rows)]
        extra = [{"best_step": b.step} if b else {} for b in picked]
        if self.folder.several:
            runs = [{**(r or {}), "seed": s, "step": self.step, **e} for s, r, e in zip(self.folder.seeds, kept, extra)]
            doc = {"stopped": stopped, "step": self.step, "runs": runs}
        else:
            doc = {**(kept[0] or {}), "stopped": stopped, "step": self.step, **extra[0]}
        if self.selecting:
            kept_params = self.state.params if self.best_params is None else self.best_params
            doc["best_params"] = self.folder.as_saved(kept_params)
        return doc


def _rows(cfg, hyper, goals, m, new: TrainState, seeds: int, seconds: float, scored: dict, constant) -> list[dict]:
    """Each seed's log row for the chunk that ended in ``new`` with step
    metrics ``m``: its losses, throughput and the metrics on each store of
    ``scored`` (``val``, ``select``)."""
    rows = []
    for i in range(seeds):
        mi, params = member(m, i), member(new.params, i)
        row = {
            "step": _step_of(new),
            "loss": float(np.mean(mi.loss)),
            "l2": float(np.mean(mi.l2)),
            "adj": float(np.mean(mi.adj)),
            "rank": float(np.mean(mi.rank)),
            "graphs_per_s": seeds * m.loss.shape[-1] * cfg.batch_size / seconds,
        }
        for part, store in scored.items():
            row[part] = evaluate(params, cfg, store, goals, hyper, constant=constant)
        rows.append(row)
    return rows


def fit(
    config: RunConfig,
    store: TrajectoryStore,
    goals: GoalTables,
    out_dir: str | Path,
    val_store: TrajectoryStore | None = None,
    select_store: TrajectoryStore | None = None,
    identity: dict | None = None,
    checkpoint_every: int = 1,
    max_chunks: int | None = None,
    quiet: bool = False,
) -> tuple[TrainState, dict]:
    """Train ``config.train`` for its ``total_steps`` on ``store`` (resuming
    from ``out_dir`` if it holds a checkpoint).

    A run resumes only itself: the checkpoint records the run's configuration
    (:func:`ovgjax.train.folder.run_identity` of ``config`` plus ``identity``,
    e.g. the data's checksums), and resuming with anything different raises
    a ``ValueError`` that lists the differences. ``config.fresh`` deletes the
    folder's checkpoint, logs and published models first. A run found
    finished returns at once with ``stopped`` = "already finished" and
    changes nothing.

    ``config.seeds`` trains one model per seed in one compiled program
    (``jax.vmap`` over the stacked states; each seed starts from the
    parameters and draws the batches of its run alone); each seed's log then
    goes to ``out_dir/seed-<s>/metrics.jsonl`` and the returned state is
    stacked along axis 0. ``val_store``: the held-out houses scored every
    chunk. ``select_store`` and ``config.patience``: model selection and
    early stopping (module doc). ``max_chunks`` ends this call after that
    many chunks (a time-sliced run: call again on the same folder to go on).

    Returns:
      (final state, summary dict with the last metrics and why it stopped;
      with several seeds, ``runs`` holds each seed's metrics). After a
      non-finite chunk the state and metrics are the last good ones. With a
      selection store the summary's metrics are those of each seed's best
      chunk, ``best_step`` names it, and ``summary["best_params"]`` holds the
      parameters to keep (stacked like the state's).
    """
    cfg, hyper, chunk_steps, patience = config.train, config.hyper, config.chunk_steps, config.patience
    if cfg.total_steps % chunk_steps:
        raise ValueError(f"total_steps={cfg.total_steps} must be a multiple of chunk_steps={chunk_steps}")
    folder = config.folder(out_dir)
    n = len(folder.seeds)
    if n > 1 and config.mesh is not None:
        raise ValueError("several seeds and a device mesh together are not supported: train the seeds one by one")
    ident = folder.identity(cfg, hyper, chunk_steps, identity)
    if config.fresh:
        folder.clear()
    saved = folder.resume(ident)
    state = _init_stack(cfg, hyper, folder.seeds)
    if saved is not None:
        state = folder.state_of(saved, state)
    best, best_params = [None] * n, None
    if select_store is not None and folder.best.is_file() and saved is not None:
        best, best_params = folder.load_best(state.params)
    run = _Run(folder, state, folder.trim_logs(_step_of(state)), best, best_params, select_store is not None)
    n_chunks, done = cfg.total_steps // chunk_steps, run.step // chunk_steps
    if done >= n_chunks or run.stale(patience, chunk_steps):
        return folder.as_saved(run.state), {"stopped": "already finished", "step": run.step}
    # The constant baseline of validation is fitted to the training set.
    constant = None if val_store is None else mean_value(store, goals, keep_unlabelled=cfg.keep_unlabelled)
    scored = {k: s for k, s in (("val", val_store), ("select", select_store)) if s is not None}
    chunk = _chunk_program(cfg, goals, chunk_steps, n, config.mesh)
    bar = None if quiet else Progress(n_chunks, "train" if not folder.several else f"train {n} seeds", start=done)
    summary = run.summary("paused")
    last = n_chunks if max_chunks is None else min(n_chunks, done + max_chunks)
    with folder.appending() as logs:
        try:
            for k in range(done, last):
                t0 = time.perf_counter()
                new, m = chunk(run.state, hyper, store)
                m = jax.device_get(m)
                seconds = time.perf_counter() - t0
                finite = np.asarray(m.finite).reshape(n, -1).all(axis=1)
                if not finite.all():
                    at = f"the chunk ending at step {_step_of(new)}{folder.seeds_named(~finite)}"
                    summary = run.summary(f"non-finite loss in {at}")
                    break
                rows = _rows(cfg, hyper, goals, m, new, n, seconds, scored, constant)
                # A model whose predictions on held-out houses are not finite is no good one either.
                sick = np.array([not all(np.isfinite(r[p]["loss"]) for p in scored) for r in rows])
                if sick.any():
                    at = f"the chunk ending at step {rows[0]['step']}{folder.seeds_named(sick)}"
                    summary = run.summary(f"non-finite validation loss after {at}")
                    break
                run.state = new
                for log, row in zip(logs, rows):
                    log.write(json.dumps(row) + "\n")
                    log.flush()
                run.keep(rows)
                if (k + 1) % checkpoint_every == 0 or k + 1 == last:
                    folder.save_state(run.state, ident)
                if run.stale(patience, chunk_steps) and k + 1 < n_chunks:
                    summary = run.summary(f"early stop: {patience} chunks without a better selection NRS")
                    if bar:
                        bar.update(k + 1, "early stop")
                    break
                summary = run.summary("finished" if k + 1 == n_chunks else "paused")
                if bar:
                    losses = " ".join(f"{r['loss']:.4f}" for r in rows)
                    bar.update(k + 1, f"loss {losses} {rows[0]['graphs_per_s']:.0f} graphs/s")
        finally:
            if bar:
                bar.close()
    folder.learning_curve()
    return folder.as_saved(run.state), summary
