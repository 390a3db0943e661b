"""The one model interface every prediction model implements (baselines now, learned models later).

A model declares the feature sub-keys it consumes, what it outputs and its config dataclass; it can fit,
predict and export itself to a self-describing file (config + parameters + format version).
"""

from __future__ import annotations

import dataclasses
import json
from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from core.errors import ConfigError

EXPORT_FORMAT_VERSION = 1


class OutputKind(StrEnum):
    TRAJECTORY = "trajectory"  # (N, T, 2) points, optionally (N, T, 2, 2) covariances
    CLASS_PROBABILITIES = "class_probabilities"


@dataclass(slots=True)
class TrajectoryPrediction:
    points: np.ndarray  # (N, T, 2) map frame, at step_s intervals after the current time
    step_s: float
    covariances: np.ndarray | None = None  # (N, T, 2, 2)
    # Multi-modal models: K trajectories (N, K, T, 2), most probable first, and their probabilities
    # (N, K); `points` is then the first mode. Single-trajectory models leave both None (k = 1).
    modes: np.ndarray | None = None
    probabilities: np.ndarray | None = None


@dataclass(slots=True)
class ClassPrediction:
    """Probabilities over a row's candidate classes (junction exits, lane sequences); masked-out
    candidates have probability 0 and every row with any candidate sums to 1."""

    probabilities: np.ndarray  # (N, K) float64
    mask: np.ndarray  # (N, K) bool: the candidate exists


@dataclass(slots=True)
class TrainingData:
    """Model inputs by sub-key plus the aligned future labels, rows in the same order.

    `keys` holds the paper's feature key per row (road_test_id, obstacle_id, timestamp_ns) and
    `log_index` the row's log (validation splits hold out whole logs); `rasters` renders the
    `semantic_map` sub-key of a row on demand (core.raster.source.SceneRasterSource) when the area has
    a map; `labels` carries the scene-label columns where they exist (behaviour, exits, sequences).
    `frames` holds each log's whole `history` table and `frame_rows` each row's index in its log's
    table, so that a model can read the other agents of a row's frame; `lane_graphs` holds each log's
    map (its own area's: a job may train on several areas), None for a log whose area has none."""

    features: dict[str, dict[str, np.ndarray]]
    future_xy: np.ndarray  # (N, T, 2)
    future_valid: np.ndarray  # (N, T)
    step_s: float
    keys: dict[str, np.ndarray] | None = None
    log_index: np.ndarray | None = None
    rasters: Any = None
    labels: dict[str, np.ndarray] | None = None
    # Per log, its label side table's lane sequences (lane codes), which `lane_sequence_candidates`
    # ids index: the generator turns a row's candidates back into paths with them.
    sequences: list[list[list[int]]] | None = None
    frames: list[Any] | None = None  # core.features.table.FeatureTable per log
    frame_rows: np.ndarray | None = None  # (N,)
    lane_graphs: list[Any] | None = None  # core.maps.model.LaneGraph per log, aligned with `frames`

    def __len__(self) -> int:
        return len(self.future_xy)

    def take(self, rows: np.ndarray) -> TrainingData:
        return TrainingData(
            {sub: {k: v[rows] for k, v in cols.items()} for sub, cols in self.features.items()},
            self.future_xy[rows], self.future_valid[rows], self.step_s,
            None if self.keys is None else {k: v[rows] for k, v in self.keys.items()},
            None if self.log_index is None else self.log_index[rows], self.rasters,
            None if self.labels is None else {k: v[rows] for k, v in self.labels.items()}, self.sequences,
            self.frames, None if self.frame_rows is None else self.frame_rows[rows], self.lane_graphs)

    def with_map(self, graph: Any) -> TrainingData:
        """Every log on one map (one area's rows), or on none."""
        self.lane_graphs = None if graph is None else [graph] * len(self.frames or [])
        return self

    def graph_of(self, log: int) -> Any:
        return None if self.lane_graphs is None else self.lane_graphs[log]

    def groups(self) -> np.ndarray:
        return self.log_index if self.log_index is not None else np.zeros(len(self), np.int64)


class PredictionModel(ABC):
    name: ClassVar[str]
    consumes: ClassVar[tuple[str, ...]]
    output: ClassVar[OutputKind]
    Config: ClassVar[type]

    def __init__(self, config: Any = None, params: dict[str, Any] | None = None) -> None:
        self.config = config if config is not None else self.Config()
        self.params: dict[str, Any] = dict(params or {})

    @classmethod
    def from_overrides(cls, overrides: dict[str, Any] | None) -> PredictionModel:
        return cls(build_config(cls.Config, cls.name, overrides))

    @abstractmethod
    def fit(self, data: TrainingData) -> dict[str, Any]:
        """Learn parameters from training data; returns fit statistics for the report."""

    @abstractmethod
    def predict(self, features: dict[str, dict[str, np.ndarray]], steps: int) -> TrajectoryPrediction:
        """Predict `steps` future points for every row of the consumed feature sub-keys."""

    def predict_data(self, data: TrainingData, steps: int) -> TrajectoryPrediction:
        """Predict for every row of `data`; models that need more than the feature columns (a raster
        rendered per row) override this."""
        return self.predict(data.features, steps)

    def applies_to(self, data: TrainingData) -> np.ndarray:
        """Rows this model predicts for (a pedestrian model: pedestrians only); all by default."""
        return np.ones(len(data), dtype=bool)

    def artifacts(self) -> dict[str, bytes]:
        """Binary files beside the JSON export (weights, ONNX graphs); none for the analytic baselines."""
        return {}

    def load_artifacts(self, files: dict[str, bytes]) -> None:
        if files:
            raise ConfigError("model has no binary artifacts to load", model=self.name, files=sorted(files))

    def warm_start_from(self, other: PredictionModel) -> bool:
        """Start training from another bundle's model of the same kind; False where not supported."""
        return False

    def export(self, path: Path) -> Path:
        doc = {
            "format_version": EXPORT_FORMAT_VERSION,
            "model": self.name,
            "output": str(self.output),
            "consumes": list(self.consumes),
            "config": dataclasses.asdict(self.config),
            "params": self.params,
        }
        path.write_text(json.dumps(doc, indent=2, sort_keys=True))
        return path

    @classmethod
    def load_document(cls, doc: dict[str, Any]) -> PredictionModel:
        if doc.get("model") != cls.name:
            raise ConfigError("model file is for another model", expected=cls.name, found=doc.get("model"))
        if doc.get("format_version") != EXPORT_FORMAT_VERSION:
            raise ConfigError("unsupported model file version", found=doc.get("format_version"))
        return cls(cls.Config(**doc["config"]), doc.get("params", {}))


def build_config(config_cls: type, model: str, overrides: dict[str, Any] | None) -> Any:
    """A model's config from a job's overrides: unknown keys and bad values are named."""
    if overrides is not None and not isinstance(overrides, dict):
        raise ConfigError(f"overrides of model {model} must be an object", model=model)
    fields = {f.name for f in dataclasses.fields(config_cls)}
    unknown = set(overrides or {}) - fields
    if unknown:
        raise ConfigError(f"unknown config key(s) {sorted(unknown)} for model {model}; known: {sorted(fields)}",
                          model=model)
    return config_cls(**(overrides or {}))
