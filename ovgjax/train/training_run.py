"""A training run from Python: fit, then publish each seed's model into its run folder;
or a grid of hyperparameters trained side by side (:func:`sweep`).

:func:`run` (``ovgjax.train.run``) is what ``ovgjax train`` runs once its flags and data are
checked: :func:`ovgjax.train.fit` (checkpoints, resume, the selection of a
chunk on held-out houses, the learning curves), then the model and summary
of every seed (``out`` for one seed, ``out/seed-S`` for several) beside the
checkpoint. A run that learned nothing publishes nothing.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.config import LOSS, TRAINING
from ovgjax.dataset.snapshots import TrajectoryStore, to_device
from ovgjax.files import write_json
from ovgjax.model.io import save_model
from ovgjax.perception.features import GoalTables
from ovgjax.progress import Progress
from ovgjax.train.folder import member
from ovgjax.train.loop import RunConfig, fit
from ovgjax.train.trainer import Hyper, TrainConfig, init_state, make_train_chunk
from ovgjax.train.validation import evaluate, mean_value


class NothingLearned(RuntimeError):
    """The run stopped before its first step (a non-finite loss at once); nothing was published."""


def run(
    config: RunConfig,
    stores: tuple[TrajectoryStore, TrajectoryStore, TrajectoryStore | None],
    goals: GoalTables,
    out: Path,
    identity: dict | None = None,
    record: dict | None = None,
) -> tuple[dict, list[tuple[Path, dict]]]:
    """Train on ``stores`` (training, validation, and the held-out training
    houses that select a chunk, or None) into ``out`` and publish every
    seed's model; returns (the run's summary, [(folder, summary)] of each
    published model). ``identity``: what a resumed run must match besides
    the settings (the data's checksums); ``record``: what each summary.json
    keeps of how the run was asked for (the command's flags).

    Raises:
      NothingLearned: stopped before any step; nothing is written.
      ValueError: a checkpoint in ``out`` of another run (from ``fit``).
    """
    c = config
    train_store, val_store, select_store = stores
    folder = c.folder(out)
    state, summary = fit(
        c,
        to_device(train_store),
        goals,
        folder.root,
        val_store=to_device(val_store),
        select_store=None if select_store is None else to_device(select_store),
        identity=identity,
    )
    if summary["stopped"] == "already finished":
        return summary, []
    if summary["step"] == 0:  # nothing was learned: publish nothing
        raise NothingLearned(f"{summary['stopped']} before any step; nothing written")
    sizes = {"train_snapshots": int(train_store.snapshots.shape[0]), "val_snapshots": int(val_store.snapshots.shape[0])}
    if select_store is not None:
        sizes["dev_snapshots"] = int(select_store.snapshots.shape[0])
    kept = folder.as_stack(summary.pop("best_params", state.params))  # the selected chunk's, with a select store
    parts = [summary] if not folder.several else [{"stopped": summary["stopped"], **r} for r in summary["runs"]]
    record = record or {}
    published = []
    for i, (where, part) in enumerate(zip(folder.seed_folders, parts)):
        part.update(sizes, args={**record, "seed": part.get("seed", c.seed)})
        save_model(where, member(kept, i), c.train.model)
        write_json(where / "summary.json", part)
        published.append((where, part))
    if folder.several:  # one seed: the run's own summary was written above
        summary.update(sizes, args=record)
        write_json(folder.root / "summary.json", summary)
    return summary, published


def sweep(
    cfg: TrainConfig,
    grid: list[tuple[float, float, int]],
    train_store: TrajectoryStore,
    val_store: TrajectoryStore,
    goals: GoalTables,
    chunk_steps: int,
) -> list[dict]:
    """Train every (learning rate, beta, seed) of ``grid`` at once (one
    compiled chunk, ``jax.vmap`` over the configurations) for
    ``cfg.total_steps`` steps and validate each with the paper's loss
    weights, so that configurations compare; one row each, in ``grid``'s
    order. A member that took a non-finite step or ends with a non-finite
    validation loss is marked ``diverged``, its metrics null."""
    n = len(grid)
    hypers = Hyper(
        jnp.array([g[0] for g in grid], jnp.float32),
        jnp.full(n, TRAINING.weight_decay),
        jnp.full(n, LOSS.alpha),
        jnp.array([g[1] for g in grid], jnp.float32),
        jnp.zeros(n, jnp.float32),
    )
    keys = jax.vmap(jax.random.key)(jnp.array([g[2] for g in grid]))
    states = jax.vmap(lambda k, h: init_state(k, cfg, h))(keys, hypers)
    step = jax.jit(jax.vmap(make_train_chunk(cfg, goals, chunk_steps), in_axes=(0, 0, None)))
    train_dev, val_dev = to_device(train_store), to_device(val_store)
    chunks = cfg.total_steps // chunk_steps
    bar = Progress(chunks, f"sweep of {n}")
    bad_steps = np.zeros(n, np.int64)  # steps a member could not take (non-finite loss or update)
    for k in range(chunks):
        states, m = step(states, hypers, train_dev)
        bad_steps += np.asarray(~m.finite).sum(1)
        bar.update(k + 1, f"mean loss {float(jnp.nanmean(m.loss)):.4f}")
    bar.close()
    rows = []
    constant = mean_value(train_dev, goals)
    for i, (lr, beta, seed_i) in enumerate(grid):
        params = member(states.params, i)
        val = evaluate(params, cfg, val_dev, goals, Hyper.default(), constant=constant)
        row = {"lr": lr, "beta": beta, "seed": seed_i, **val, "diverged": False}
        if bad_steps[i] or not np.isfinite(val["loss"]):
            row.update({k: None for k in val})  # a diverged model's metrics mean nothing: all null
            row["diverged"] = True
            row["reason"] = (
                f"{int(bad_steps[i])} of {cfg.total_steps} steps were not finite"
                if bad_steps[i]
                else "the validation loss is not finite"
            )
        rows.append(row)
    return rows
