"""The one batched episode loop and the interfaces it runs.

``base`` holds the interfaces (``Policy``, ``PoseEstimator``, the simulator's
``Sim``), ``loop`` the jitted rollout (``make_rollout``), ``batches`` the
host side that runs episode lists through it in fixed-size batches
(``run_batches``), shared by data collection and evaluation.
"""

from ovgjax.rollout.base import Observation, Policy, PoseEstimator, Sim, SimState
from ovgjax.rollout.batches import Batch, agent_steps, batch_inputs, field_shape, fit_boxes, run_batches
from ovgjax.rollout.loop import RolloutOutput, make_rollout

__all__ = [
    "Batch",
    "Observation",
    "Policy",
    "PoseEstimator",
    "RolloutOutput",
    "Sim",
    "SimState",
    "agent_steps",
    "batch_inputs",
    "field_shape",
    "fit_boxes",
    "make_rollout",
    "run_batches",
]
