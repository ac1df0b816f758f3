"""The one batched episode loop and the interfaces it runs.

``base`` holds the interfaces (``Policy``, ``PoseEstimator``, the simulator's
``Sim``), ``loop`` the jitted rollout (``make_rollout``), ``batches`` the
host side that runs episode lists through it in fixed-size batches
(``run_batches``, which refuses a program too large for the free memory
before it runs), shared by data collection and evaluation.
"""

from ovgjax.rollout.base import Observation, Policy, PoseEstimator, Sim, SimState
from ovgjax.rollout.batches import (
    Batch,
    ProgramTooLarge,
    agent_steps,
    batch_inputs,
    field_shape,
    fit_boxes,
    program_bytes,
    run_batches,
)
from ovgjax.rollout.loop import RolloutOutput, make_rollout

__all__ = [
    "Batch",
    "Observation",
    "Policy",
    "PoseEstimator",
    "ProgramTooLarge",
    "RolloutOutput",
    "Sim",
    "SimState",
    "agent_steps",
    "batch_inputs",
    "field_shape",
    "fit_boxes",
    "make_rollout",
    "program_bytes",
    "run_batches",
]
