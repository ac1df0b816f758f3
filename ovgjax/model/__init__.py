"""OVGNet: a pure-JAX GCN predicting object values, and its loss."""

from ovgjax.model.ovgnet import (
    GraphBatch,
    LossParts,
    OVGNetConfig,
    apply,
    init,
    loss,
    normalised_adjacency,
    rank_loss,
)

__all__ = ["GraphBatch", "LossParts", "OVGNetConfig", "apply", "init", "loss", "normalised_adjacency", "rank_loss"]
