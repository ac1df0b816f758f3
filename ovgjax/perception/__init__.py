"""Perception: text embeddings, the commonsense prior, visual encoders, node
features theta = (phi, psi, mu), oracle object values, the goal detector."""

from ovgjax.perception.commonsense import commonsense_table, import_files, parse_line
from ovgjax.perception.features import (
    DETECTORS,
    Detection,
    DetectorSpec,
    GoalTables,
    Sightings,
    commonsense_score,
    confirm,
    detect_goal,
    forget,
    goal_tables,
    info_feature,
    make_semantic_encoder,
    no_sightings,
    node_features,
    object_value_labels,
)
from ovgjax.perception.text import TextTable, build_text_table, text_table, vocabulary

__all__ = [
    "DETECTORS",
    "Detection",
    "DetectorSpec",
    "GoalTables",
    "Sightings",
    "TextTable",
    "build_text_table",
    "commonsense_score",
    "commonsense_table",
    "confirm",
    "detect_goal",
    "forget",
    "goal_tables",
    "import_files",
    "info_feature",
    "make_semantic_encoder",
    "no_sightings",
    "node_features",
    "object_value_labels",
    "parse_line",
    "text_table",
    "vocabulary",
]
