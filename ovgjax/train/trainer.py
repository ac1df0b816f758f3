"""The OVGNet trainer: optax Adam with weight decay, a step schedule, and
``lax.scan`` over steps inside one jit; vmappable over hyperparameters.

The hyperparameters a sweep varies (learning rate, weight decay, loss
weights) are a pytree of arrays (:class:`Hyper`), and the optimizer is built
from them inside the traced step, so ``jax.vmap`` over a stack of
:class:`TrainState`/:class:`Hyper` trains every configuration in one
compiled program. Batches are random snapshots gathered on device from the
store (no per-example Python).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ovgjax.benchmark import abstract_nbytes
from ovgjax.config import LOSS, TRAINING
from ovgjax.dataset.snapshots import TrajectoryStore, candidates, fitted, goal_cosines, snapshot_batch
from ovgjax.model.ovgnet import REFERENCE_MODEL, OVGNetConfig, apply, init, loss, rank_loss
from ovgjax.perception.features import MU_GEOMETRY, GoalTables


@dataclass(frozen=True)
class TrainConfig:
    """Static training settings.

    Attributes:
      model: OVGNet settings; batch_size: snapshots a step; total_steps: the
      run's length (the schedule's horizon); decay_at: fractions of
      ``total_steps`` where the learning rate is multiplied by ``lr_decay``;
      keep_unlabelled: also fit the nodes whose label fell back to 0 (no
      navigable cell within the snap radius; left out by default);
      stop_neighbour: no gradient through the neighbour's prediction in the
      adjacency loss (``ovgjax.model.ovgnet.loss``); rank_temperature: T of
      the ranking term (``ovgjax.model.ovgnet.rank_loss``, weighted by
      ``Hyper.gamma``).
    """

    model: OVGNetConfig
    batch_size: int = TRAINING.batch_size
    total_steps: int = 1000
    decay_at: tuple[float, ...] = TRAINING.lr_decay_at
    lr_decay: float = TRAINING.lr_decay
    keep_unlabelled: bool = False
    stop_neighbour: bool = False
    rank_temperature: float = 0.02


def loss_mask(cfg: TrainConfig, snap) -> jax.Array:
    """bool[B, N]: the nodes the loss fits (valid, and labelled unless kept)."""
    return fitted(snap, cfg.keep_unlabelled)


class Hyper(NamedTuple):
    """Traced hyperparameters (float32[] each; stack them to sweep): the
    learning rate, weight decay, and the weights of the loss's L2 (alpha),
    adjacency-difference (beta) and ranking (gamma; 0 = the paper's loss) terms."""

    learning_rate: jax.Array
    weight_decay: jax.Array
    alpha: jax.Array
    beta: jax.Array
    gamma: jax.Array

    @staticmethod
    def default() -> Hyper:
        return Hyper(
            jnp.float32(TRAINING.learning_rate),
            jnp.float32(TRAINING.weight_decay),
            jnp.float32(LOSS.alpha),
            jnp.float32(LOSS.beta),
            jnp.float32(0.0),
        )


class TrainState(NamedTuple):
    """params (OVGNet), opt_state (optax), step int32[], key (PRNG)."""

    params: dict
    opt_state: object
    step: jax.Array
    key: jax.Array


def optimizer(cfg: TrainConfig, hyper: Hyper) -> optax.GradientTransformation:
    """Adam, decoupled weight decay, and the step-decayed learning rate."""
    bounds = [int(f * cfg.total_steps) for f in cfg.decay_at]

    def lr(count):
        factor = jnp.prod(jnp.where(count >= jnp.asarray(bounds), cfg.lr_decay, 1.0)) if bounds else 1.0
        return -hyper.learning_rate * factor

    return optax.chain(
        optax.scale_by_adam(), optax.add_decayed_weights(hyper.weight_decay), optax.scale_by_schedule(lr)
    )


def init_state(key: jax.Array, cfg: TrainConfig, hyper: Hyper) -> TrainState:
    k_param, k_data = jax.random.split(key)
    params = init(k_param, cfg.model)
    return TrainState(params, optimizer(cfg, hyper).init(params), jnp.int32(0), k_data)


class StepMetrics(NamedTuple):
    """Per step: loss, l2, adj, rank (float32[]), finite bool[]."""

    loss: jax.Array
    l2: jax.Array
    adj: jax.Array
    rank: jax.Array
    finite: jax.Array


def data_mesh(devices=None) -> Mesh:
    """A 1-D mesh named ``data`` over ``devices`` (default: all local devices)."""
    import numpy as np

    return Mesh(np.array(devices if devices is not None else jax.local_devices()), ("data",))


def shard_batch(tree, mesh: Mesh | None):
    """Constrain every array of ``tree`` to be split along axis 0 over ``mesh``."""
    if mesh is None:
        return tree
    return jax.lax.with_sharding_constraint(tree, NamedSharding(mesh, PartitionSpec("data")))


def make_train_chunk(cfg: TrainConfig, goals: GoalTables, num_steps: int, mesh: Mesh | None = None):
    """``chunk(state, hyper, store) -> (state, StepMetrics[num_steps])``: a
    ``lax.scan`` of ``num_steps`` optimisation steps (not jitted: wrap it in
    ``jax.jit``, or ``jax.jit(jax.vmap(...))`` to sweep).

    A step whose loss, gradients or updated parameters are not finite leaves
    the state as it was and reports ``finite = False``.

    With ``mesh`` (data parallelism), each step's batch is split along the
    batch axis over the mesh's devices and the parameters stay replicated;
    XLA all-reduces the gradients. ``batch_size`` must divide evenly.
    """

    def objective(params, snap, hyper, k_drop):
        v_hat = apply(params, snap.graphs, cfg.model, key=k_drop)
        mask = loss_mask(cfg, snap)
        parts = loss(v_hat, snap.labels, snap.graphs.edges, mask, hyper.alpha, hyper.beta, cfg.stop_neighbour)
        rank = rank_loss(v_hat, snap.labels, candidates(snap.graphs) & mask, cfg.rank_temperature)
        return parts.total + hyper.gamma * rank, (parts, rank)

    def one(state: TrainState, hyper: Hyper, store: TrajectoryStore, cosines: jax.Array):
        key, k_batch = jax.random.split(state.key)
        k_drop = None
        if cfg.model.dropout > 0:  # static; without dropout the key sequence is the same as ever
            key, k_drop = jax.random.split(key)
        idx = jax.random.randint(k_batch, (cfg.batch_size,), 0, store.snapshots.shape[0])
        snap = shard_batch(snapshot_batch(store, idx, goals, cosines), mesh)
        (total, (parts, rank)), grads = jax.value_and_grad(objective, has_aux=True)(state.params, snap, hyper, k_drop)
        opt = optimizer(cfg, hyper)
        updates, opt_state = opt.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        # The loss, the gradients and the parameters they lead to must all be
        # finite (a finite gradient times a NaN learning rate is not).
        all_finite = lambda tree: jnp.all(
            jnp.array([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)])
        )
        finite = jnp.isfinite(total) & all_finite(grads) & all_finite(params)
        keep = lambda new, old: jax.tree_util.tree_map(lambda a, b: jnp.where(finite, a, b), new, old)
        new = TrainState(keep(params, state.params), keep(opt_state, state.opt_state), state.step + 1, key)
        return new, StepMetrics(total, parts.l2, parts.adj, rank, finite)

    if mesh is not None and cfg.batch_size % mesh.size:
        raise ValueError(f"batch_size={cfg.batch_size} does not split over {mesh.size} devices")

    def chunk(state: TrainState, hyper: Hyper, store: TrajectoryStore):
        cosines = goal_cosines(store, goals)  # once a chunk, for all its steps
        return jax.lax.scan(lambda s, _: one(s, hyper, store, cosines), state, None, length=num_steps)

    return chunk


def predict(params: dict, cfg: TrainConfig, store: TrajectoryStore, goals: GoalTables, idx: jax.Array, cosines=None):
    """(v_hat float32[B, N], Snapshots) of the snapshots ``idx`` (``cosines``:
    ``ovgjax.dataset.snapshots.goal_cosines`` of ``store``, or None)."""
    snap = snapshot_batch(store, idx, goals, cosines)
    return apply(params, snap.graphs, cfg.model), snap


def model_config(
    store: TrajectoryStore, table, layers: int, width: int, reference: bool = False, **switches
) -> OVGNetConfig:
    """OVGNet sized for ``store``'s placeholders and ``table``'s text
    embeddings (``switches``: the other ``OVGNetConfig`` fields; ``reference``:
    from ``OVGNetConfig.reference``, whose fields ``switches`` may not set)."""
    p = store.feat_idx.shape[2]
    dims = {"visual_dim": p * table.dim, "psi_dim": p, "mu_dim": MU_GEOMETRY + table.dim}
    rest = {"num_layers": layers, "width": width, "placeholders": p, **switches}
    if reference:
        clash = sorted(set(switches) & set(REFERENCE_MODEL))
        if clash:
            raise ValueError(f"model_config: the reference model sets {', '.join(clash)} itself")
        return OVGNetConfig.reference(**dims, **rest)
    return OVGNetConfig(**dims, **rest)


class MemoryEstimate(NamedTuple):
    """Bytes a training program holds at its peak (:func:`train_memory`)."""

    step: int  # the step's own arrays: gathered features, activations, gradients
    state: int  # parameters and Adam's two moments, read and written
    stores: int  # the snapshot stores on the device

    @property
    def total(self) -> int:
        return self.step + self.state + self.stores


def train_memory(model: OVGNetConfig, batch: int, nodes: int, members: int = 1, store_bytes: int = 0) -> MemoryEstimate:
    """The peak memory of a training chunk of ``members`` vmapped runs (seeds
    or sweep configurations) at ``batch`` snapshots of ``nodes`` nodes a step,
    from the shapes alone (nothing is compiled). ``store_bytes``: the stores
    it trains and validates on.

    A step's peak is whichever phase holds more per node (float32): building
    the batch, about 1.6 copies of the gathered placeholders (P x D; 3.3
    while psi was computed from them, ``snapshot_batch``), or the backward
    pass through the GCN, about 0.8 of those plus 3 x width and 2 x (side
    input + head width) per layer; the slot encoder adds 2 x P x slot_width
    to both. The coefficients were fitted to XLA's ``memory_analysis()`` of
    the compiled chunk (the gather's at 32 to 128 nodes and 2 layers of 64,
    where XLA's figure was 1.39 to 1.64 copies; the backward pass's at 128
    nodes, 4 to 10 layers of width 128 to 512, with and without slots, 5% off
    it or less); ``tests/test_train.py`` holds the estimate against the
    compiled program's figure."""
    p, d = model.placeholders, model.visual_dim // model.placeholders
    slots = 2 * p * model.slot_width
    gather = 1.6 * p * d + slots
    per_layer = 3 * model.width + 2 * (model.side_dim + model.head_width * model.head_depth)
    backward = 0.8 * p * d + model.num_layers * per_layer + slots + 2 * model.out_hidden * (model.out_depth - 1)
    step = members * int(4 * nodes * batch * max(gather, backward))
    params = abstract_nbytes(lambda: init(jax.random.key(0), model))  # float32
    return MemoryEstimate(step, 6 * params * members, int(store_bytes))  # state in and out: params, m, v


def epoch_steps(epochs: float, snapshots: int, batch: int, chunk: int) -> int:
    """Steps of ``epochs`` passes over ``snapshots`` at ``batch`` a step,
    rounded up to whole chunks."""
    steps = max(1, math.ceil(epochs * snapshots / batch))
    return -(-steps // chunk) * chunk
