"""`Predictor.from_bundle(path).predict(frame)`: a bundle's models run on board, frame by frame.

This first version runs the history-only models: the learned LSTM through onnxruntime (its graph and
input/output signature from the bundle), and the analytic Kalman filter and constant velocity.
Every obstacle gets the first model of its type's list in `DEFAULT_DISPATCH` that the bundle has;
the rows of one model are batched per frame. Direct predictions are extended to 8 s with
core.models.extension (the function the evaluation stage uses). Priority, the map-based models and
trajectory generation are the next steps (docs/onboard.md).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.bundles.archive import read_verified_bundle
from core.errors import BundleError
from core.features.annotate import TYPE_CODES
from core.features.table import FeatureTable
from core.logs.contract import PerceptionFrame
from core.models.extension import extend
from core.models.inputs import current_pose, gaussian_covariances, history_inputs, to_map_covariances, to_map_points
from core.onboard.history import BufferConfig, ObstacleBuffers

HORIZON_STEPS = 80  # 8 s at 0.1 s
# Per obstacle type, the models to use, first available first.
DEFAULT_DISPATCH = {"vehicle": ("lstm", "kalman", "constant_velocity"),
                    "pedestrian": ("kalman", "constant_velocity"),
                    "other": ("kalman", "constant_velocity")}
_NUMPY_MODELS = ("kalman", "constant_velocity")


@dataclass(slots=True)
class ObstaclePrediction:
    track_id: str
    model: str
    points: np.ndarray  # (80, 2) map frame, 0.1 s to 8 s
    covariances: np.ndarray | None  # (80, 2, 2)
    probability: float = 1.0


class _OnnxTrajectory:
    def __init__(self, graph: bytes, signature: dict) -> None:
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.log_severity_level = 3
        self.session = ort.InferenceSession(graph, options, providers=["CPUExecutionProvider"])
        self.inputs = [i["name"] for i in signature["inputs"]]
        if self.inputs != ["history"]:
            raise BundleError("this runtime runs history-only graphs so far", inputs=",".join(self.inputs))
        out = signature["outputs"][0]
        self.uncertainty = len(out["channels"]) == 5
        self.step_s = float(out["step_s"])

    def predict(self, hist: dict[str, np.ndarray], vehicle: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        (out,) = self.session.run(None, {"history": history_inputs(hist)})
        out = out.astype(np.float64)
        cov = gaussian_covariances(out[..., 2:4], out[..., 4]) if self.uncertainty else None
        pts, cov = extend(out[..., :2], cov, self.step_s, HORIZON_STEPS, vehicle)
        origin, heading = current_pose(hist)
        return to_map_points(pts, origin, heading), (to_map_covariances(cov, heading) if self.uncertainty else None)


class _NumpyTrajectory:
    def __init__(self, doc: dict) -> None:
        from core.models.registry import model_class  # the analytic baselines import no torch

        self.model = model_class(doc["model"]).load_document(doc)

    def predict(self, hist: dict[str, np.ndarray], vehicle: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        pred = self.model.predict({"history": hist}, HORIZON_STEPS)
        return pred.points, pred.covariances


class Predictor:
    def __init__(self, manifest: dict, runners: dict, buffers: ObstacleBuffers) -> None:
        self.manifest, self.runners, self.buffers = manifest, runners, buffers

    @classmethod
    def from_bundle(cls, path: Path | str, buffer_config: BufferConfig | None = None) -> Predictor:
        """Load a bundle whose hashes check out (a vehicle installs it with `fleetcast pull --install`,
        which verifies its signature first)."""
        manifest, files = read_verified_bundle(Path(path))
        runners: dict = {}
        for name, entry in manifest["models"].items():
            if entry.get("output") != "trajectory":
                continue
            signature = entry.get("signature") or {}
            if entry.get("backend") == "onnx" and [i["name"] for i in signature.get("inputs", [])] == ["history"]:
                runners[name] = _OnnxTrajectory(files[entry["artifacts"]["model.onnx"]], signature)
            elif name in _NUMPY_MODELS:
                runners[name] = _NumpyTrajectory(json.loads(files[entry["path"]]))
        if not runners:
            raise BundleError("the bundle has no model this runtime can run", models=",".join(manifest["models"]))
        return cls(manifest, runners, ObstacleBuffers(buffer_config))

    def model_for(self, type_code: int) -> str:
        kind = {TYPE_CODES["vehicle"]: "vehicle", TYPE_CODES["pedestrian"]: "pedestrian"}.get(int(type_code), "other")
        for name in DEFAULT_DISPATCH[kind]:
            if name in self.runners:
                return name
        raise BundleError("no model of the bundle serves this obstacle type", type=kind)

    def observe(self, frame: PerceptionFrame) -> FeatureTable:
        """Take a frame into the buffers; the `history` rows of its obstacles."""
        self.buffers.add(frame)
        return self.buffers.history_now()

    def run(self, name: str, hist: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray | None]:
        """One model on a batch of `history` rows: points (n, 80, 2) and covariances or None."""
        return self.runners[name].predict(hist, hist["type"] != TYPE_CODES["pedestrian"])

    def predict(self, frame: PerceptionFrame) -> list[ObstaclePrediction]:
        table = self.observe(frame)
        hist = table.columns
        chosen = np.array([self.model_for(t) for t in hist["type"]]) if len(table) else np.array([], str)
        out: list[ObstaclePrediction] = []
        for name in sorted(set(chosen.tolist())):
            rows = np.flatnonzero(chosen == name)
            sub = {k: v[rows] for k, v in hist.items()}
            points, covs = self.run(name, sub)
            for k, r in enumerate(rows.tolist()):
                out.append(ObstaclePrediction(str(table.obstacle_ids[r]), name, points[k],
                                              None if covs is None else covs[k]))
        return out
