"""Training data: OVGs collected along shortest paths, snapshots derived on device."""

from ovgjax.dataset.collect import batch_inputs, collect, fit_boxes
from ovgjax.dataset.snapshots import (
    TrajectoryStore,
    candidates,
    concat,
    from_ovgs,
    naive_snapshot_bytes,
    nbytes,
    snapshot_batch,
    to_device,
)

__all__ = [
    "TrajectoryStore", "batch_inputs", "candidates", "collect", "concat", "fit_boxes", "from_ovgs",
    "naive_snapshot_bytes", "nbytes", "snapshot_batch", "to_device",
]
