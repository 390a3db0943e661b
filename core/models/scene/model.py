"""The scene model behind the PredictionModel interface: fit through the one training loop, predict K
modes with probabilities in the map frame (the most probable one as `points`), export state dict + ONNX
+ signature. Where the area has no map the lane slots stay empty and it reads history and neighbours.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from core.errors import ConfigError
from core.logs.contract import TYPE_CODES
from core.maps.model import LaneGraph
from core.models.base import OutputKind, TrainingData, TrajectoryPrediction
from core.models.inputs import HISTORY_CHANNELS, to_obstacle_points
from core.models.neural import onnx_export
from core.models.neural.torch_model import TorchModel
from core.models.neural.training import BatchedDataset
from core.models.scene.config import SceneConfig
from core.models.scene.inputs import (
    AGENT_CHANNELS,
    FEED_NAMES,
    PIECE_CHANNELS,
    POSE_CHANNELS,
    MapPolylines,
    SceneRows,
    concat_scene_rows,
    map_polylines,
    scene_rows,
)
from core.models.scene.net import SceneExport, SceneNet, multimodal_loss
from core.models.scene.outputs import to_prediction

PREDICT_BATCH = 512
INPUT_NAMES = list(FEED_NAMES)
OUTPUT_NAMES = ["modes", "probabilities"]


def polylines_for(graph: LaneGraph | None, config: SceneConfig) -> MapPolylines | None:
    return None if graph is None else map_polylines(graph, config.lane_piece_m, config.lane_points)


def rows_of(data: TrainingData, config: SceneConfig) -> SceneRows:
    """The scene rows of every row of `data`, each log's targets among that log's samples of their frame,
    on that log's own map (a job may train on several areas; the inputs are map-relative)."""
    if data.frames is None or data.frame_rows is None or data.log_index is None:
        raise ConfigError("the scene model needs its rows' frames (every sample of their logs)", model="scene")
    order, parts = [], []
    polys: dict[int, MapPolylines | None] = {}  # per map object: logs of one area share their polylines
    for i, table in enumerate(data.frames):
        sel = np.flatnonzero(data.log_index == i)
        if len(sel):
            graph = data.graph_of(i)
            if id(graph) not in polys:
                polys[id(graph)] = polylines_for(graph, config)
            parts.append(scene_rows(table.columns, data.frame_rows[sel], table.timestamps_ns, polys[id(graph)],
                                    config.agents, config.agent_radius_m, config.lanes, config.lane_radius_m,
                                    config.lane_points))
            order.append(sel)
    if not parts:
        raise ConfigError("no rows to build scene inputs for", model="scene")
    rows = concat_scene_rows(parts)
    back = np.empty(len(data), np.int64)
    back[np.concatenate(order)] = np.arange(len(data))
    return rows.take(back)


def _mirrored(x: torch.Tensor, channels: tuple[str, ...], negate: tuple[str, ...],
              swap: tuple[str, str] | None = None) -> torch.Tensor:
    sign = torch.ones(len(channels))
    sign[[channels.index(c) for c in negate]] = -1.0
    order = list(range(len(channels)))
    if swap is not None:
        a, b = channels.index(swap[0]), channels.index(swap[1])
        order[a], order[b] = b, a
    return x[..., order] * sign


def _flip(x: torch.Tensor, rows: torch.Tensor, channels: tuple[str, ...], negate: tuple[str, ...],
          swap: tuple[str, str] | None = None) -> torch.Tensor:
    return torch.where(rows.view((-1,) + (1,) * (x.dim() - 1)), _mirrored(x, channels, negate, swap), x)


def mirror_batch(batch: dict[str, torch.Tensor], rows: torch.Tensor) -> dict[str, torch.Tensor]:
    """The batch with `rows` mirrored left to right in the target's frame (y → −y): the scene of a car
    driving the mirror image of the road. Lane relations swap left and right; everything else keeps.
    Pieces are shared by rows, so the mirrored rows read mirrored copies appended after the originals."""
    out = dict(batch)
    out["history"] = _flip(batch["history"], rows, HISTORY_CHANNELS, ("rel_y", "sin_rel_heading"))
    out["agents"] = _flip(batch["agents"], rows, AGENT_CHANNELS, ("rel_y", "sin_rel_heading"))
    pieces = batch["pieces"]
    out["pieces"] = torch.cat([pieces, _mirrored(pieces, PIECE_CHANNELS, ("y", "dir_y"))])
    out["lane_index"] = batch["lane_index"] + rows.unsqueeze(1) * len(pieces)
    out["lane_pose"] = _flip(batch["lane_pose"], rows, POSE_CHANNELS, ("rel_y", "sin_rel_heading"), ("left", "right"))
    out["target"] = _flip(batch["target"], rows, ("x", "y"), ("y",))
    return out


class SceneDataset(BatchedDataset):
    def __init__(self, rows: SceneRows, target: np.ndarray, valid: np.ndarray) -> None:
        self.rows, self.target, self.valid = rows, target, valid

    def __len__(self) -> int:
        return len(self.rows)

    def __getitems__(self, indices: list[int]) -> dict[str, torch.Tensor]:
        idx = np.asarray(indices)
        # Built per batch: the agent and lane channels of a whole data set would be gigabytes.
        batch = {k: torch.from_numpy(v) for k, v in self.rows.feeds(idx).items()}
        batch["target"] = torch.from_numpy(self.target[idx])
        batch["valid"] = torch.from_numpy(self.valid[idx])
        return batch


class SceneModel(TorchModel):
    name = "scene"
    consumes = ("history",)
    output = OutputKind.TRAJECTORY
    Config = SceneConfig

    def build_net(self) -> SceneNet:
        c = self.config
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(c.seed)
            return SceneNet(c.steps, c.modes, c.hidden, c.heads, c.layers, self.params.get("history_steps", 20),
                            c.step_s)

    def loss(self, net: torch.nn.Module, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, int]:
        if net.training and self.config.mirror > 0:
            batch = mirror_batch(batch, torch.rand(batch["history"].shape[0]) < self.config.mirror)
        modes, logits = net(*(batch[k] for k in INPUT_NAMES))
        c = self.config
        return (multimodal_loss(modes, logits, batch["target"], batch["valid"], c.mode_loss_weight, c.top_loss_weight,
                                c.central_loss_weight, c.score_temperature_m),
                int(batch["history"].shape[0]))

    def fit(self, data: TrainingData) -> dict[str, Any]:
        if abs(data.step_s - self.config.step_s) > 1e-9:
            raise ConfigError("label step differs from the model's step_s", model=self.name, labels=data.step_s,
                              model_step_s=self.config.step_s)
        usable = data.future_valid[:, 0] & data.features["history"]["history_valid"][:, -1]
        if not usable.any():
            raise ConfigError("no training sample has a current position and a future", model=self.name)
        sub = data.take(np.flatnonzero(usable))
        self.params["history_steps"] = int(sub.features["history"]["history_valid"].shape[1])
        self.params["map"] = any(g is not None for g in sub.lane_graphs or [])
        rows = rows_of(sub, self.config)
        t = min(self.config.steps, sub.future_xy.shape[1])
        target = to_obstacle_points(sub.future_xy[:, :t], rows.origin, rows.heading).astype(np.float32)
        return self.fit_network(SceneDataset(rows, target, sub.future_valid[:, :t].copy()), sub.groups())

    @torch.no_grad()
    def predict_feeds(self, feeds: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Modes (n, K, T, 2) in the obstacle frame and probabilities (n, K), as the ONNX graph gives."""
        self.net.eval()
        modes, logits = self.net(*(torch.from_numpy(feeds[k]) for k in INPUT_NAMES))
        return modes.numpy().astype(np.float64), torch.softmax(logits, -1).numpy().astype(np.float64)

    def predict_data(self, data: TrainingData, steps: int) -> TrajectoryPrediction:
        rows = rows_of(data, self.config)
        n, k = len(rows), self.config.modes
        modes, probs = np.zeros((n, k, self.config.steps, 2)), np.zeros((n, k))
        for a in range(0, n, PREDICT_BATCH):
            b = min(a + PREDICT_BATCH, n)
            modes[a:b], probs[a:b] = self.predict_feeds(rows.feeds(slice(a, b)))
        vehicle = data.features["history"]["type"] != TYPE_CODES["pedestrian"]
        return to_prediction(modes, probs, rows.origin, rows.heading, vehicle, self.config.step_s, steps)

    def predict(self, features: dict[str, dict[str, np.ndarray]], steps: int) -> TrajectoryPrediction:
        raise ConfigError("the scene model predicts from whole frames: use predict_data", model=self.name)

    def example_inputs(self, batch: int = 2) -> tuple[torch.Tensor, ...]:
        c, h = self.config, self.params.get("history_steps", 20)
        g = torch.Generator().manual_seed(0)
        pieces = 3 * batch  # the distinct pieces of a frame: a dynamic axis of its own
        return (torch.rand(batch, h, len(HISTORY_CHANNELS), generator=g),
                torch.rand(batch, c.agents, h, len(AGENT_CHANNELS), generator=g),
                (torch.rand(batch, c.agents, generator=g) > 0.3).float(),
                torch.rand(pieces, c.lane_points, len(PIECE_CHANNELS), generator=g),
                torch.randint(0, pieces, (batch, c.lanes), generator=g),
                torch.rand(batch, c.lanes, len(POSE_CHANNELS), generator=g),
                (torch.rand(batch, c.lanes, generator=g) > 0.3).float())

    def signature(self) -> dict[str, Any]:
        c, h = self.config, self.params.get("history_steps", 20)
        built = "core.models.scene.inputs.scene_rows + SceneRows.feeds"
        inputs = [
            {"name": "history", "dtype": "float32", "shape": ["batch", h, len(HISTORY_CHANNELS)],
             "channels": list(HISTORY_CHANNELS), "built_by": "core.models.inputs.history_inputs"},
            {"name": "agents", "dtype": "float32", "shape": ["batch", c.agents, h, len(AGENT_CHANNELS)],
             "channels": list(AGENT_CHANNELS), "frame": "target (x forward, y left), metres / 10", "built_by": built},
            {"name": "agent_mask", "dtype": "float32", "shape": ["batch", c.agents], "built_by": built},
            {"name": "pieces", "dtype": "float32", "shape": ["pieces", c.lane_points, len(PIECE_CHANNELS)],
             "channels": list(PIECE_CHANNELS), "frame": "the piece's own (origin its centroid, x along its chord), "
             "metres / 10", "built_by": built},
            {"name": "lane_index", "dtype": "int64", "shape": ["batch", c.lanes], "built_by": built},
            {"name": "lane_pose", "dtype": "float32", "shape": ["batch", c.lanes, len(POSE_CHANNELS)],
             "channels": list(POSE_CHANNELS), "frame": "the piece's frame in the target's, metres / 10",
             "built_by": built},
            {"name": "lane_mask", "dtype": "float32", "shape": ["batch", c.lanes], "built_by": built},
        ]
        outputs = [{"name": "modes", "dtype": "float32", "shape": ["batch", c.modes, c.steps, 2],
                    "channels": ["x", "y"], "frame": "obstacle (x forward, y left), metres", "step_s": c.step_s},
                   {"name": "probabilities", "dtype": "float32", "shape": ["batch", c.modes]}]
        return {"inputs": inputs, "outputs": outputs, "opset": onnx_export.OPSET}

    def export_onnx(self) -> bytes:
        return onnx_export.export_module(SceneExport(self.net), self.example_inputs(), INPUT_NAMES, OUTPUT_NAMES,
                                         first_axes={"pieces": "pieces"})
