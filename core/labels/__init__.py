"""Automatic annotation beyond futures: lane assignment, behaviour, lane-sequence and junction-exit
labels, scenario and priority, and the vector features of the lane-sequence and exit models
(docs/annotation.md). One module per label family; `annotate_labels` runs them all on a log."""

from core.labels.annotate import MAP_SUB_KEYS, Annotation, annotate_labels, annotate_with_features
from core.labels.classes import N_SECTORS, Behaviour, Priority, Relation, Scenario, Special
from core.labels.config import LabelConfig
from core.labels.statistics import label_statistics
from core.labels.table import LabelTable, SideTable

__all__ = [
    "MAP_SUB_KEYS",
    "N_SECTORS",
    "Annotation",
    "Behaviour",
    "LabelConfig",
    "LabelTable",
    "Priority",
    "Relation",
    "Scenario",
    "SideTable",
    "Special",
    "annotate_labels",
    "annotate_with_features",
    "label_statistics",
]
