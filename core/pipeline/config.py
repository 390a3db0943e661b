"""Job configuration: defaults, validated overrides and the config hashes artifacts are addressed by."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from core.checks import number
from core.errors import ConfigError
from core.evaluation.metrics import EvaluationConfig
from core.features.annotate import AnnotateConfig
from core.features.history import HistoryConfig
from core.features.pedestrian import PedestrianNeighbourhoodConfig
from core.labels.config import LabelConfig
from core.models.registry import DEFAULT_MODELS, model_config
from core.onboard.dispatch import DispatchConfig
from core.trajectory.config import GenerationConfig
from core.tuning.config import AutoTuneConfig, TuneConfig


@dataclass(frozen=True, slots=True)
class TrainingWindowsConfig:
    """Which rows the learned models train on: denser than evaluation windows (overlapping samples are
    fine for training), each with enough history and at least some future; partial futures are masked."""

    stride_steps: int = 2  # a sample every 0.2 s per obstacle
    min_history_points: int = 2
    max_samples: int = 200_000  # per job; a seeded subset beyond this bounds memory on big areas
    seed: int = 0

    def __post_init__(self) -> None:
        number("training", "stride_steps", self.stride_steps, 1, 10_000, integer=True)
        number("training", "min_history_points", self.min_history_points, 1, 200, integer=True)
        number("training", "max_samples", self.max_samples, 1, 100_000_000, integer=True)
        number("training", "seed", self.seed, 0, 2**32 - 1, integer=True)


@dataclass(frozen=True, slots=True)
class JobConfig:
    annotate: AnnotateConfig = field(default_factory=AnnotateConfig)
    history: HistoryConfig = field(default_factory=HistoryConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    tune: TuneConfig = field(default_factory=TuneConfig)
    labels: LabelConfig = field(default_factory=LabelConfig)
    pedestrian: PedestrianNeighbourhoodConfig = field(default_factory=PedestrianNeighbourhoodConfig)
    training: TrainingWindowsConfig = field(default_factory=TrainingWindowsConfig)
    generation: GenerationConfig = field(default_factory=GenerationConfig)
    autotune: AutoTuneConfig = field(default_factory=AutoTuneConfig)
    onboard: DispatchConfig = field(default_factory=DispatchConfig)  # which model runs which obstacle
    models: tuple[str, ...] = DEFAULT_MODELS
    model_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))


def _build(cls: type, section: str, overrides: dict[str, Any]) -> Any:
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(overrides) - set(known)
    if unknown:
        raise ConfigError(f"unknown config key(s) {sorted(unknown)} in section {section!r}; known: {sorted(known)}",
                          section=section)
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    try:
        return cls(**values)
    except TypeError as e:
        raise ConfigError(f"invalid config in section {section!r}: {e}", section=section) from e


def job_config(models: list[str] | None, overrides: dict[str, Any] | None) -> JobConfig:
    """Defaults plus overrides: {"annotate": {...}, "history": {...}, "evaluation": {...}, "tune": {...},
    "generation": {...}, "autotune": {...}, "onboard": {"vehicle_caution": [...], ...},
    "models": {"kalman": {...}}}. Unknown sections or keys are errors, not silently ignored."""
    overrides = dict(overrides or {})
    sections = {"annotate": AnnotateConfig, "history": HistoryConfig, "evaluation": EvaluationConfig,
                "tune": TuneConfig, "labels": LabelConfig, "pedestrian": PedestrianNeighbourhoodConfig,
                "training": TrainingWindowsConfig, "generation": GenerationConfig, "autotune": AutoTuneConfig,
                "onboard": DispatchConfig}
    unknown = set(overrides) - set(sections) - {"models"}
    if unknown:
        raise ConfigError(f"unknown config section(s) {sorted(unknown)}; known: {sorted([*sections, 'models'])}")
    names = tuple(models or DEFAULT_MODELS)
    if not names:
        raise ConfigError("a job needs at least one model")
    model_overrides = overrides.get("models", {}) or {}
    if not isinstance(model_overrides, dict):
        raise ConfigError("config.models must map model names to their overrides", section="models")
    built = {k: _build(cls, k, overrides.get(k, {}) or {}) for k, cls in sections.items()}
    step_s = built["annotate"].step_s
    for name in set(names) | set(model_overrides):
        model_cfg = model_config(name, model_overrides.get(name))  # validates now, not mid-job
        model_step = getattr(model_cfg, "step_s", step_s)
        if model_step != step_s:
            raise ConfigError(f"models.{name}.step_s ({model_step}) must equal annotate.step_s ({step_s})")
    for section in ("history", "evaluation", "labels", "pedestrian", "generation"):
        if built[section].step_s != step_s:
            raise ConfigError(f"{section}.step_s ({built[section].step_s}) must equal annotate.step_s ({step_s})")
    horizon = built["annotate"].horizon_s
    too_long = [h for h in built["evaluation"].horizons_s if h > horizon + 1e-9]
    if too_long:
        raise ConfigError(f"evaluation.horizons_s {too_long} exceed annotate.horizon_s ({horizon})")
    if built["tune"].horizon_s > horizon + 1e-9:
        raise ConfigError(f"tune.horizon_s ({built['tune'].horizon_s}) exceeds annotate.horizon_s ({horizon})")
    return JobConfig(models=names, model_overrides=model_overrides, **built)


def config_from_dict(doc: dict[str, Any]) -> JobConfig:
    sections = {k: doc[k] for k in ("annotate", "history", "evaluation", "tune", "labels", "pedestrian",
                                           "training", "generation", "autotune", "onboard") if k in doc}
    return job_config(list(doc["models"]), {**sections, "models": doc.get("model_overrides", {})})


def config_hash(*parts: Any) -> str:
    """Short stable hash of JSON-serialisable parts: artifact keys derive from inputs + config."""
    blob = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:24]
