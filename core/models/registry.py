"""Every model family, declared once. Jobs name families; bundles record them; the onboard runtime, the
tune stage and the report's baselines read what they need from here.

A family's entry names its parts by "module:attribute" and they are imported on first use, so that a
process that only validates a job (the API) or runs the analytic baselines never loads torch, and so
that this module, which sits low in core, points at its runtime and tuning parts without importing them.
Adding a family: its package (config, network, model) and one entry below (docs/architecture.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from core.entry_points import load as _load
from core.errors import ConfigError
from core.models.base import PredictionModel, build_config

# How a bundle runs a family on board (core/onboard/runners.py RUNNERS implements each kind).
ONNX_TRAJECTORY = "onnx_trajectory"  # an exported network: history (and raster / neighbours) → trajectory
NUMPY_TRAJECTORY = "numpy_trajectory"  # an analytic model, from its JSON document
ONNX_INTENTION = "onnx_intention"  # probabilities over candidate exits / lane sequences: generation's priors
ONNX_SCENE = "onnx_scene"  # an exported network over a frame's agents and the map's polylines → K modes
ONBOARD_KINDS = (ONNX_TRAJECTORY, NUMPY_TRAJECTORY, ONNX_INTENTION, ONNX_SCENE)


@dataclass(frozen=True, slots=True)
class ModelFamily:
    name: str
    model: str  # the PredictionModel class
    onboard: str  # one of ONBOARD_KINDS
    # The config dataclass, importable without torch; None where the model's own module is light.
    config: str | None = None
    # Intention families: builds the candidates and mask the network reads from a row's features; the
    # function training uses, called by the onboard runtime as (features by sub-key, config document).
    candidate_inputs: str | None = None
    # Tuned on held-in data after training (core/tuning), as (tune config, step_s, model, rows, progress).
    tune: str | None = None
    # Class families: the heuristic they are reported against (core.models.class_heuristics) and the
    # feature sub-key it reads.
    class_baseline: tuple[str, str] | None = None
    baseline: bool = False  # an analytic reference every learned model is compared with

    def model_class(self) -> type[PredictionModel]:
        return _load(self.model)

    def config_class(self) -> type:
        return _load(self.config) if self.config else self.model_class().Config

    def candidate_builder(self) -> Callable[..., Any]:
        if self.candidate_inputs is None:
            raise ConfigError("model family has no candidate inputs", model=self.name)
        return _load(self.candidate_inputs)

    def tune_hook(self) -> Callable[..., dict[str, Any]] | None:
        return _load(self.tune) if self.tune else None


FAMILIES: tuple[ModelFamily, ...] = (
    ModelFamily("constant_velocity", "core.models.constant_velocity:ConstantVelocityModel", NUMPY_TRAJECTORY,
                baseline=True),
    ModelFamily("kalman", "core.models.kalman:KalmanModel", NUMPY_TRAJECTORY, baseline=True,
                tune="core.tuning.kalman_noise:tune_process_noise"),
    ModelFamily("lstm", "core.models.lstm.model:LSTMModel", ONNX_TRAJECTORY, "core.models.lstm.config:LSTMConfig"),
    ModelFamily("semantic_lstm", "core.models.lstm.model:SemanticLSTMModel", ONNX_TRAJECTORY,
                "core.models.lstm.config:SemanticLSTMConfig"),
    ModelFamily("semantic_lstm_uncertainty", "core.models.lstm.model:SemanticLSTMUncertaintyModel", ONNX_TRAJECTORY,
                "core.models.lstm.config:SemanticLSTMConfig"),
    ModelFamily("junction_exit", "core.models.intentions.junction_exit:JunctionExitModel", ONNX_INTENTION,
                "core.models.intentions.config:JunctionExitConfig",
                candidate_inputs="core.models.intentions.inputs:exit_candidates",
                class_baseline=("nearest_exit_by_heading", "junction")),
    ModelFamily("lane_sequence", "core.models.intentions.lane_sequence:LaneSequenceModel", ONNX_INTENTION,
                "core.models.intentions.config:LaneSequenceConfig",
                candidate_inputs="core.models.intentions.inputs:lane_sequence_candidates",
                class_baseline=("smallest_offset_sequence", "lane_sequence")),
    ModelFamily("pedestrian", "core.models.pedestrian.model:PedestrianModel", ONNX_TRAJECTORY,
                "core.models.pedestrian.config:PedestrianConfig"),
    ModelFamily("scene", "core.models.scene.model:SceneModel", ONNX_SCENE, "core.models.scene.config:SceneConfig"),
)
_BY_NAME = {f.name: f for f in FAMILIES}
assert all(f.onboard in ONBOARD_KINDS for f in FAMILIES)

MODEL_NAMES: tuple[str, ...] = tuple(_BY_NAME)
# Every model the product trains; a job on an area without a map or without pedestrians reports the
# models that cannot apply as skipped, with the reason.
DEFAULT_MODELS: tuple[str, ...] = MODEL_NAMES
BASELINES: tuple[str, ...] = tuple(f.name for f in FAMILIES if f.baseline)


def family(name: str) -> ModelFamily:
    found = _BY_NAME.get(name)
    if found is None:
        raise ConfigError(f"unknown model {name!r}; available: {sorted(_BY_NAME)}", model=name)
    return found


def families_run_as(kind: str) -> tuple[str, ...]:
    """The families a bundle runs on board as `kind` (one of ONBOARD_KINDS), in registry order."""
    return tuple(f.name for f in FAMILIES if f.onboard == kind)


def model_class(name: str) -> type[PredictionModel]:
    return family(name).model_class()


def config_class(name: str) -> type:
    """The config dataclass of model `name`, without importing the model (nor torch)."""
    return family(name).config_class()


def model_config(name: str, overrides: dict | None) -> object:
    """Model `name`'s config with `overrides` applied and validated, as a job would build it."""
    return build_config(config_class(name), name, overrides)
