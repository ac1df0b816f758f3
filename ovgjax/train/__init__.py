"""Training OVGNet: the jitted, vmappable trainer and OVGNet metrics."""

from ovgjax.train.metrics import OVGNetMetrics, ovgnet_metrics, random_nrs, summarise
from ovgjax.train.trainer import (
    Hyper,
    StepMetrics,
    TrainConfig,
    TrainState,
    data_mesh,
    init_state,
    make_train_chunk,
    optimizer,
    predict,
    shard_batch,
)

__all__ = [
    "Hyper",
    "OVGNetMetrics",
    "StepMetrics",
    "TrainConfig",
    "TrainState",
    "data_mesh",
    "init_state",
    "make_train_chunk",
    "shard_batch",
    "optimizer",
    "ovgnet_metrics",
    "predict",
    "random_nrs",
    "summarise",
]
