"""Social-attention pedestrian model behind the PredictionModel interface: pedestrians only.

The target's relative history goes through an LSTM; each of its K nearest neighbours' histories (the
`pedestrian` sub-key, already in the target's frame) through a shared LSTM. The target encoding
attends over the neighbour encodings (multi-head dot product, masked by which slots hold somebody) and
an MLP maps [target, context] to all `steps` future displacements at once, in the obstacle frame.

With `cv_residual` the network predicts a correction to constant velocity (from the last two history
points) and its last layer starts at zero, so an untrained or briefly trained model is the
constant-velocity baseline rather than noise: the pedestrian data sets are small and CPU budgets short.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import nn

from core.errors import ConfigError
from core.logs.contract import TYPE_CODES
from core.models.base import OutputKind, TrainingData, TrajectoryPrediction
from core.models.extension import extend
from core.models.inputs import (
    HISTORY_CHANNELS,
    POSITION_SCALE_M,
    current_pose,
    history_inputs,
    to_map_points,
    to_obstacle_points,
)
from core.models.lstm.net import masked_distance, masked_mse
from core.models.neural import onnx_export
from core.models.neural.torch_model import TorchModel
from core.models.neural.training import (
    BatchedDataset,
)
from core.models.pedestrian.config import PEDESTRIAN_LOSSES, PedestrianConfig
from core.models.pedestrian.inputs import NEIGHBOUR_CHANNELS, neighbour_inputs

PREDICT_BATCH = 256
PEDESTRIAN = TYPE_CODES["pedestrian"]
MASKED_SCORE = -1e4  # added to masked attention scores: exp() underflows to 0, and no -inf to make NaN


LOSSES = {"mse": masked_mse, "distance": masked_distance}
assert tuple(LOSSES) == PEDESTRIAN_LOSSES  # the config validates names without importing torch


class PedestrianNet(nn.Module):
    def __init__(self, steps: int = 30, hidden: int = 64, embed: int = 32, neighbour_hidden: int = 32,
                 heads: int = 2, cv_residual: bool = True) -> None:
        super().__init__()
        self.steps, self.heads, self.head_dim, self.cv_residual = steps, heads, hidden // heads, cv_residual
        self.history_embed = nn.Sequential(nn.Linear(len(HISTORY_CHANNELS), embed), nn.ReLU())
        self.history_lstm = nn.LSTM(embed, hidden, batch_first=True)
        self.neighbour_embed = nn.Sequential(nn.Linear(len(NEIGHBOUR_CHANNELS), embed), nn.ReLU())
        self.neighbour_lstm = nn.LSTM(embed, neighbour_hidden, batch_first=True)
        self.query = nn.Linear(hidden, hidden)
        self.key = nn.Linear(neighbour_hidden, hidden)
        self.value = nn.Linear(neighbour_hidden, hidden)
        self.head = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                                  nn.Linear(hidden, 2 * steps))
        if cv_residual:
            nn.init.zeros_(self.head[-1].weight)
            nn.init.zeros_(self.head[-1].bias)
        self.register_buffer("ticks", torch.arange(1, steps + 1, dtype=torch.float32).view(1, steps, 1),
                             persistent=False)

    def forward(self, history: torch.Tensor, neighbours: torch.Tensor, neighbour_mask: torch.Tensor) -> torch.Tensor:
        """(B, H, 6), (B, K, Hn, 7), (B, K) → (B, steps, 2) positions in metres, obstacle frame."""
        b, k = neighbours.shape[0], neighbours.shape[1]
        _, (h, _) = self.history_lstm(self.history_embed(history))
        target = h[0]
        flat = neighbours.reshape(b * k, neighbours.shape[2], neighbours.shape[3])
        _, (hn, _) = self.neighbour_lstm(self.neighbour_embed(flat))
        encoded = hn[0].reshape(b, k, -1)
        d = self.head_dim
        q = self.query(target).reshape(b, self.heads, 1, d)
        keys = self.key(encoded).reshape(b, k, self.heads, d).transpose(1, 2)  # (B, heads, K, d)
        values = self.value(encoded).reshape(b, k, self.heads, d).transpose(1, 2)
        mask = neighbour_mask.reshape(b, 1, k)
        scores = (q * keys).sum(-1) / math.sqrt(d) + (1.0 - mask) * MASKED_SCORE
        # With nobody around the softmax is uniform over empty slots; the mask zeroes it: context 0.
        weights = torch.softmax(scores, dim=-1) * mask
        context = (weights.unsqueeze(-1) * values).sum(2).reshape(b, -1)
        out = torch.cumsum(self.head(torch.cat([target, context], dim=1)).reshape(b, self.steps, 2), dim=1)
        if self.cv_residual:
            # Last displacement per step, scaled frame; zero where the previous point is missing.
            step = (history[:, -1, :2] - history[:, -2, :2]) * history[:, -2, 5:6]
            out = out + step.unsqueeze(1) * self.ticks
        return out * POSITION_SCALE_M


class PedestrianDataset(BatchedDataset):
    def __init__(self, data: TrainingData, steps: int) -> None:
        hist = data.features["history"]
        self.history = history_inputs(hist)
        self.pedestrian = {k: data.features["pedestrian"][k] for k in ("neighbour_xy", "neighbour_valid",
                                                                       "neighbour_type")}
        origin, heading = current_pose(hist)
        t = min(steps, data.future_xy.shape[1])
        self.target = to_obstacle_points(data.future_xy[:, :t], origin, heading).astype(np.float32)
        self.valid = data.future_valid[:, :t].copy()

    def __len__(self) -> int:
        return len(self.history)

    def __getitems__(self, indices: list[int]) -> dict[str, torch.Tensor]:
        idx = np.asarray(indices)
        # Built per batch: the (N, K, H, 7) float tensor of a whole data set would be several times its columns.
        neighbours, mask = neighbour_inputs({k: v[idx] for k, v in self.pedestrian.items()})
        return {"history": torch.from_numpy(self.history[idx]), "neighbours": torch.from_numpy(neighbours),
                "neighbour_mask": torch.from_numpy(mask), "target": torch.from_numpy(self.target[idx]),
                "valid": torch.from_numpy(self.valid[idx])}


class PedestrianModel(TorchModel):
    """Predicts for pedestrian rows only; every other row's points are NaN (see applies_to)."""

    name = "pedestrian"
    consumes = ("history", "pedestrian")
    output = OutputKind.TRAJECTORY
    Config = PedestrianConfig

    def build_net(self) -> PedestrianNet:
        """Initial weights from the config's seed, so that the same config and data train to the same
        weights whatever else has drawn from torch's global generator before."""
        c = self.config
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(c.seed)
            return PedestrianNet(c.steps, c.hidden, c.embed, c.neighbour_hidden, c.heads, c.cv_residual)

    def applies_to(self, data: TrainingData) -> np.ndarray:
        return _is_pedestrian(data.features)

    def loss(self, net: torch.nn.Module, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, int]:
        pred = net(batch["history"], batch["neighbours"], batch["neighbour_mask"])
        return LOSSES[self.config.loss](pred, batch["target"], batch["valid"]), int(batch["history"].shape[0])

    def fit(self, data: TrainingData) -> dict[str, Any]:
        if abs(data.step_s - self.config.step_s) > 1e-9:
            raise ConfigError("label step differs from the model's step_s", model=self.name, labels=data.step_s,
                              model_step_s=self.config.step_s)
        usable = _is_pedestrian(data.features) & data.future_valid[:, 0] & \
            data.features["history"]["history_valid"][:, -1]
        if not usable.any():
            raise ConfigError("no pedestrian sample has a current position and a future", model=self.name)
        sub = data.take(np.flatnonzero(usable))
        self.params["history_steps"] = int(sub.features["history"]["history_valid"].shape[1])
        self.params["neighbours"], self.params["neighbour_history_steps"] = \
            (int(n) for n in sub.features["pedestrian"]["neighbour_valid"].shape[1:])
        return self.fit_network(PedestrianDataset(sub, self.config.steps), sub.groups())

    @torch.no_grad()
    def predict_obstacle_frame(self, history: np.ndarray, neighbours: np.ndarray, mask: np.ndarray) -> np.ndarray:
        self.net.eval()
        out = self.net(torch.from_numpy(history), torch.from_numpy(neighbours), torch.from_numpy(mask))
        return out.numpy().astype(np.float64)

    def predict(self, features: dict[str, dict[str, np.ndarray]], steps: int) -> TrajectoryPrediction:
        hist = features["history"]
        rows = np.flatnonzero(_is_pedestrian(features))
        points = np.full((len(hist["type"]), steps, 2), np.nan)
        if len(rows):
            ped = {k: features["pedestrian"][k][rows] for k in ("neighbour_xy", "neighbour_valid", "neighbour_type")}
            history = history_inputs({k: v[rows] for k, v in hist.items()})
            out = np.zeros((len(rows), self.config.steps, 2))
            for a in range(0, len(rows), PREDICT_BATCH):
                b = min(a + PREDICT_BATCH, len(rows))
                neighbours, mask = neighbour_inputs({k: v[a:b] for k, v in ped.items()})
                out[a:b] = self.predict_obstacle_frame(history[a:b], neighbours, mask)
            # The network predicts 3 s; beyond it constant velocity extends it, as onboard.
            out, _ = extend(out, None, self.config.step_s, steps, np.zeros(len(rows), bool), with_covariances=False)
            origin, heading = current_pose({k: v[rows] for k, v in hist.items()})
            points[rows] = to_map_points(out, origin, heading)
        return TrajectoryPrediction(points, self.config.step_s)


    def example_inputs(self, batch: int = 2) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        p = self.params
        g = torch.Generator().manual_seed(0)
        history = torch.rand(batch, p.get("history_steps", 20), len(HISTORY_CHANNELS), generator=g)
        k, hn = p.get("neighbours", 8), p.get("neighbour_history_steps", 20)
        neighbours = torch.rand(batch, k, hn, len(NEIGHBOUR_CHANNELS), generator=g)
        return history, neighbours, (torch.rand(batch, k, generator=g) > 0.3).float()

    def signature(self) -> dict[str, Any]:
        p = self.params
        h, k, hn = p.get("history_steps", 20), p.get("neighbours", 8), p.get("neighbour_history_steps", 20)
        inputs = [
            {"name": "history", "dtype": "float32", "shape": ["batch", h, len(HISTORY_CHANNELS)],
             "channels": list(HISTORY_CHANNELS), "built_by": "core.models.inputs.history_inputs"},
            {"name": "neighbours", "dtype": "float32", "shape": ["batch", k, hn, len(NEIGHBOUR_CHANNELS)],
             "channels": list(NEIGHBOUR_CHANNELS), "frame": "target pedestrian (x forward, y left), metres / 10",
             "built_by": "core.models.pedestrian.inputs.neighbour_inputs"},
            {"name": "neighbour_mask", "dtype": "float32", "shape": ["batch", k], "values": "1 occupied, 0 empty",
             "built_by": "core.models.pedestrian.inputs.neighbour_inputs"},
        ]
        outputs = [{"name": "trajectory", "dtype": "float32", "shape": ["batch", self.config.steps, 2],
                    "channels": ["x", "y"], "frame": "obstacle (x forward, y left), metres",
                    "step_s": self.config.step_s}]
        return {"inputs": inputs, "outputs": outputs, "opset": onnx_export.OPSET}

    def export_onnx(self) -> bytes:
        return onnx_export.export_module(self.net, self.example_inputs(),
                                         ["history", "neighbours", "neighbour_mask"], ["trajectory"])

def _is_pedestrian(features: dict[str, dict[str, np.ndarray]]) -> np.ndarray:
    return np.asarray(features["history"]["type"]) == PEDESTRIAN
