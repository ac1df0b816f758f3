"""Training OVGNet: the jitted, vmappable trainer, the host loop (checkpoints, seeds side by side), metrics."""

from ovgjax.train.folder import RunFolder, load_checkpoint, save_checkpoint
from ovgjax.train.loop import RunConfig, fit
from ovgjax.train.metrics import OVGNetMetrics, ovgnet_metrics, random_nrs, summarise
from ovgjax.train.trainer import (
    Hyper,
    MemoryEstimate,
    StepMetrics,
    TrainConfig,
    TrainState,
    data_mesh,
    epoch_steps,
    init_state,
    make_train_chunk,
    model_config,
    optimizer,
    predict,
    shard_batch,
    train_memory,
)
from ovgjax.train.training_run import NothingLearned, run, sweep
from ovgjax.train.validation import evaluate, mean_value

__all__ = [
    "Hyper",
    "MemoryEstimate",
    "NothingLearned",
    "OVGNetMetrics",
    "RunConfig",
    "RunFolder",
    "StepMetrics",
    "TrainConfig",
    "TrainState",
    "data_mesh",
    "epoch_steps",
    "evaluate",
    "fit",
    "init_state",
    "load_checkpoint",
    "make_train_chunk",
    "mean_value",
    "model_config",
    "shard_batch",
    "train_memory",
    "optimizer",
    "ovgnet_metrics",
    "predict",
    "random_nrs",
    "run",
    "save_checkpoint",
    "summarise",
    "sweep",
]
