"""Training data: OVGs collected along shortest paths, snapshots derived on device."""

from ovgjax.dataset.collect import batch_inputs, fit_boxes, fitted_collector, make_collector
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
    "TrajectoryStore", "batch_inputs", "candidates", "concat", "fit_boxes", "fitted_collector", "from_ovgs",
    "make_collector", "naive_snapshot_bytes", "nbytes", "snapshot_batch", "to_device",
]
