"""Perception: text embeddings, the commonsense prior, visual encoders, node
features theta = (phi, psi, mu), oracle object values (``features``), the goal
detector (``detector``)."""

from ovgjax.perception.commonsense import commonsense_table, fold_report, import_files, parse_line, room_distribution
from ovgjax.perception.detector import (
    DETECTORS,
    Detection,
    DetectorSpec,
    Sightings,
    confirm,
    detect_goal,
    forget,
    no_sightings,
)
from ovgjax.perception.features import (
    CLEAN_SCENE,
    ENCODERS,
    GoalTables,
    SceneEncoderSpec,
    commonsense_score,
    goal_tables,
    info_feature,
    make_area_encoder,
    make_encoder,
    make_scene_encoder,
    node_features,
    object_value_labels,
)
from ovgjax.perception.text import TextTable, build_text_table, text_table, vocabulary

__all__ = [
    "CLEAN_SCENE",
    "DETECTORS",
    "ENCODERS",
    "Detection",
    "DetectorSpec",
    "GoalTables",
    "SceneEncoderSpec",
    "Sightings",
    "TextTable",
    "build_text_table",
    "commonsense_score",
    "commonsense_table",
    "fold_report",
    "confirm",
    "detect_goal",
    "forget",
    "goal_tables",
    "import_files",
    "info_feature",
    "make_area_encoder",
    "make_encoder",
    "make_scene_encoder",
    "no_sightings",
    "node_features",
    "object_value_labels",
    "parse_line",
    "room_distribution",
    "text_table",
    "vocabulary",
]
