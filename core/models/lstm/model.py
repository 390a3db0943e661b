"""LSTM, semantic map + LSTM, and semantic map + LSTM + uncertainty behind the PredictionModel interface:
fit through the one training loop, predict in the map frame, export state dict + ONNX + signature."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch

from core.errors import ConfigError
from core.logs.contract import TYPE_CODES
from core.models.base import OutputKind, TrainingData, TrajectoryPrediction
from core.models.extension import extend
from core.models.inputs import (
    current_pose,
    gaussian_covariances,
    history_inputs,
    raster_inputs,
    to_map_covariances,
    to_map_points,
    to_obstacle_points,
)
from core.models.lstm.config import LSTMConfig, SemanticLSTMConfig
from core.models.lstm.net import TrajectoryNet, gaussian_nll, masked_distance, masked_mse
from core.models.neural import onnx_export
from core.models.neural.torch_model import TorchModel
from core.models.neural.training import (
    BatchedDataset,
    fit,
    seed_everything,
    training_fields,
)
from core.raster.source import SceneRasterSource, with_output_px

PEDESTRIAN_TYPE = TYPE_CODES["pedestrian"]

PREDICT_BATCH = 256


class TrajectoryDataset(BatchedDataset):
    def __init__(self, data: TrainingData, steps: int, rasters: SceneRasterSource | None) -> None:
        hist = data.features["history"]
        self.history = history_inputs(hist)
        origin, heading = current_pose(hist)
        t = min(steps, data.future_xy.shape[1])
        self.target = to_obstacle_points(data.future_xy[:, :t], origin, heading).astype(np.float32)
        self.valid = data.future_valid[:, :t].copy()
        self.rasters = rasters
        if rasters is not None:
            if data.keys is None or data.log_index is None:
                raise ConfigError("a semantic-map model needs row keys and log indices to render rasters")
            self.log_index, self.obstacle_id = data.log_index, data.keys["obstacle_id"]
            self.timestamp_ns = data.keys["timestamp_ns"]

    def __len__(self) -> int:
        return len(self.history)

    def __getitems__(self, indices: list[int]) -> dict[str, torch.Tensor]:
        idx = np.asarray(indices)
        batch = {"history": torch.from_numpy(self.history[idx]), "target": torch.from_numpy(self.target[idx]),
                 "valid": torch.from_numpy(self.valid[idx])}
        if self.rasters is not None:
            images = self.rasters.render_many(self.log_index[idx], self.obstacle_id[idx], self.timestamp_ns[idx])
            batch["raster"] = torch.from_numpy(raster_inputs(images))
        return batch


class NeuralTrajectoryModel(TorchModel):
    """Shared by the three trajectory networks; subclasses fix the map encoder and the output head."""

    output = OutputKind.TRAJECTORY
    uses_map: ClassVar[bool] = False
    uncertainty: ClassVar[bool] = False

    def build_net(self) -> TrajectoryNet:
        c = self.config
        return TrajectoryNet(steps=c.steps, hidden=c.hidden, embed=c.embed,
                             map_dim=getattr(c, "map_dim", 0) if self.uses_map else 0,
                             uncertainty=self.uncertainty, width_mult=getattr(c, "width_mult", 1.0),
                             init_weights=getattr(c, "init_weights", None), step_s=c.step_s,
                             velocity_prior=c.velocity_prior)

    def _rasters(self, data: TrainingData) -> SceneRasterSource | None:
        if not self.uses_map:
            return None
        if data.rasters is None:
            raise ConfigError(f"model {self.name} needs the area's map (semantic_map rasters); the job has none",
                              model=self.name)
        return with_output_px(data.rasters, self.config.raster_px)

    def loss(self, net: torch.nn.Module, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, int]:
        pred = net(batch["history"], batch.get("raster"))
        fn = gaussian_nll if self.uncertainty else {"mse": masked_mse, "distance": masked_distance}[self.config.loss]
        return fn(pred, batch["target"], batch["valid"]), int(batch["history"].shape[0])

    def fit(self, data: TrainingData) -> dict[str, Any]:
        usable = data.future_valid[:, 0] & data.features["history"]["history_valid"][:, -1]
        if not usable.any():
            raise ConfigError("no training sample has a current position and a future", model=self.name)
        sub = data.take(np.flatnonzero(usable))
        ds = TrajectoryDataset(sub, self.config.steps, self._rasters(sub))
        initial = self.new_weights()
        seed_everything(self.config.seed)
        self.net = self.build_net()  # seeded initialisation: the same config and data give the same weights
        result = fit(self.net, ds, sub.groups(), self.loss, training_fields(self.config), self.progress,
                     channels_last=self.uses_map, initial_state=initial, checkpoint=self.checkpoint)
        self.params["fit"] = result.report()
        self.params["warm_started"] = initial is not None
        self.params["signature"] = onnx_export.trajectory_signature(self)
        return self.params["fit"]

    @torch.no_grad()
    def predict_obstacle_frame(self, history: np.ndarray, raster: np.ndarray | None) -> np.ndarray:
        self.net.eval()
        r = None if raster is None else torch.from_numpy(raster)
        return self.net(torch.from_numpy(history), r).numpy().astype(np.float64)

    def predict_data(self, data: TrainingData, steps: int) -> TrajectoryPrediction:
        rasters = self._rasters(data)
        hist = data.features["history"]
        inputs = history_inputs(hist)
        origin, heading = current_pose(hist)
        out = np.zeros((len(inputs), self.config.steps, 5 if self.uncertainty else 2))
        for a in range(0, len(inputs), PREDICT_BATCH):
            b = min(a + PREDICT_BATCH, len(inputs))
            image = None
            if rasters is not None:
                image = raster_inputs(rasters.render_many(data.log_index[a:b], data.keys["obstacle_id"][a:b],
                                                          data.keys["timestamp_ns"][a:b]))
            out[a:b] = self.predict_obstacle_frame(inputs[a:b], image)
        return self._to_prediction(out, origin, heading, steps, hist["type"] != PEDESTRIAN_TYPE)

    def predict(self, features: dict[str, dict[str, np.ndarray]], steps: int) -> TrajectoryPrediction:
        if self.uses_map:
            raise ConfigError(f"model {self.name} predicts from rasters: use predict_data", model=self.name)
        return self.predict_data(TrainingData(features, np.zeros((0, 0, 2)), np.zeros((0, 0), bool), 0.1), steps)

    def _to_prediction(self, out: np.ndarray, origin: np.ndarray, heading: np.ndarray,
                       steps: int, vehicle: np.ndarray) -> TrajectoryPrediction:
        # The network predicts its fixed horizon; beyond it the kinematic extension takes over (CTRV for
        # vehicles, constant velocity for pedestrians), as onboard (core/models/extension.py). It is
        # rotation-invariant, so it runs in the obstacle frame before the one transform to the map.
        cov = gaussian_covariances(out[..., 2:4], out[..., 4]) if self.uncertainty else None
        pts, cov_ext = extend(out[..., :2], cov, self.config.step_s, steps, vehicle)
        points = to_map_points(pts, origin, heading)
        return TrajectoryPrediction(points, self.config.step_s,
                                    to_map_covariances(cov_ext, heading) if self.uncertainty else None)

    def export_onnx(self) -> bytes:
        return onnx_export.export_trajectory(self)


class LSTMModel(NeuralTrajectoryModel):
    name = "lstm"
    consumes = ("history",)
    Config = LSTMConfig


class SemanticLSTMModel(NeuralTrajectoryModel):
    name = "semantic_lstm"
    consumes = ("history", "semantic_map")
    Config = SemanticLSTMConfig
    uses_map = True


class SemanticLSTMUncertaintyModel(NeuralTrajectoryModel):
    name = "semantic_lstm_uncertainty"
    consumes = ("history", "semantic_map")
    Config = SemanticLSTMConfig
    uses_map = True
    uncertainty = True
