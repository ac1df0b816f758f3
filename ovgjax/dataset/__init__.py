"""Training data: OVGs collected by a mix of policies, snapshots derived on device."""

from ovgjax.dataset.collect import (
    POLICIES,
    assign_policies,
    collecting_policy,
    decision_steps,
    fitted_collector,
    history_size,
    make_collector,
)
from ovgjax.dataset.generate import CollectConfig, collect_store
from ovgjax.dataset.snapshots import (
    Snapshots,
    TrajectoryStore,
    candidates,
    concat,
    from_ovgs,
    naive_snapshot_bytes,
    nbytes,
    snapshot_batch,
    to_device,
)
from ovgjax.dataset.storage import load_store

__all__ = [
    "POLICIES",
    "CollectConfig",
    "Snapshots",
    "TrajectoryStore",
    "assign_policies",
    "candidates",
    "collect_store",
    "collecting_policy",
    "concat",
    "decision_steps",
    "fitted_collector",
    "from_ovgs",
    "history_size",
    "load_store",
    "make_collector",
    "naive_snapshot_bytes",
    "nbytes",
    "snapshot_batch",
    "to_device",
]
