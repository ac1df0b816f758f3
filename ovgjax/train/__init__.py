"""Training OVGNet: the jitted, vmappable trainer and OVGNet metrics."""

from ovgjax.train.metrics import OVGNetMetrics, ovgnet_metrics, random_nrs, summarise
from ovgjax.train.trainer import Hyper, StepMetrics, TrainConfig, TrainState, init_state, make_train_chunk, optimizer, predict

__all__ = [
    "Hyper", "OVGNetMetrics", "StepMetrics", "TrainConfig", "TrainState", "init_state", "make_train_chunk",
    "optimizer", "ovgnet_metrics", "predict", "random_nrs", "summarise",
]
