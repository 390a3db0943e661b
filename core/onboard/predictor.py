"""`Predictor.from_bundle(path).predict(frame)`: a bundle's models run on board, frame by frame.

Models this runtime runs:
- the history-only trajectory models: the learned LSTM through onnxruntime (its graph and
  input/output signature from the bundle), the Kalman filter and constant velocity (numpy);
- where the bundle carries its area's map and tuned cost weights: the exit and lane-sequence models
  (onnxruntime, inputs from core.models.candidate_inputs) as intention priors, and trajectory
  generation along the intentions (core.trajectory) with the area's θ.

Every obstacle gets the first model of its type's list in `DEFAULT_DISPATCH` that the bundle has; the
rows of one model are batched per frame. Direct predictions are extended to 8 s with
core.models.extension (the function the evaluation stage uses). Priority (caution / normal / ignore)
and the semantic-map models are not run yet (docs/onboard.md): every vehicle is treated as normal,
which is also the annotation's rule for logs without an ego.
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
from core.labels.config import LabelConfig
from core.labels.lane_geometry import LaneGeometry, lane_geometry
from core.logs.contract import PerceptionFrame
from core.logs.tracks import Track
from core.models.candidate_inputs import exit_inputs, history_window, lane_sequence_inputs
from core.models.extension import extend
from core.models.inputs import current_pose, gaussian_covariances, history_inputs, to_map_covariances, to_map_points
from core.onboard.history import BufferConfig, ObstacleBuffers
from core.onboard.scene import FrameScene, frame_scene
from core.trajectory.config import GenerationConfig
from core.trajectory.cost import CostWeights
from core.trajectory.generate import generate
from core.trajectory.intentions import row_intentions
from core.trajectory.state import states_from_history

HORIZON_STEPS = 80  # 8 s at 0.1 s
# Per obstacle type, the models to use, first available first.
DEFAULT_DISPATCH = {"vehicle": ("generation", "lstm", "kalman", "constant_velocity"),
                    "pedestrian": ("kalman", "constant_velocity"),
                    "other": ("kalman", "constant_velocity")}
_NUMPY_MODELS = ("kalman", "constant_velocity")
VEHICLE = TYPE_CODES["vehicle"]


@dataclass(slots=True)
class ObstaclePrediction:
    track_id: str
    model: str
    points: np.ndarray  # (80, 2) map frame, 0.1 s to 8 s
    covariances: np.ndarray | None  # (80, 2, 2)
    probability: float = 1.0


@dataclass(slots=True)
class FrameRows:
    """A frame's obstacles as model inputs: the `history` rows and, with a map, their scene."""

    history: FeatureTable
    scene: FrameScene | None

    def take(self, rows: np.ndarray) -> FrameRows:
        scene = None
        if self.scene is not None:
            s = self.scene
            scene = FrameScene({sub: {k: v[rows] for k, v in cols.items()} for sub, cols in s.features.items()},
                               {k: v[rows] for k, v in s.labels.items()}, s.sequences)
        return FrameRows(self.history.take(rows), scene)


def _last_sample(track: Track) -> Track:
    return Track(track.track_id, track.type, *(np.asarray(getattr(track, f))[-1:] for f in
                                                 ("timestamps_ns", "x", "y", "heading", "vx", "vy", "length", "width")))


def _ort_session(graph: bytes):  # noqa: ANN202 - onnxruntime.InferenceSession
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.log_severity_level = 3
    return ort.InferenceSession(graph, options, providers=["CPUExecutionProvider"])


class _OnnxTrajectory:
    def __init__(self, graph: bytes, signature: dict) -> None:
        self.session = _ort_session(graph)
        out = signature["outputs"][0]
        self.uncertainty = len(out["channels"]) == 5
        self.step_s = float(out["step_s"])

    def predict(self, rows: FrameRows, priors: dict) -> tuple[np.ndarray, np.ndarray | None]:
        hist = rows.history.columns
        (out,) = self.session.run(None, {"history": history_inputs(hist)})
        out = out.astype(np.float64)
        cov = gaussian_covariances(out[..., 2:4], out[..., 4]) if self.uncertainty else None
        pts, cov = extend(out[..., :2], cov, self.step_s, HORIZON_STEPS, hist["type"] != TYPE_CODES["pedestrian"])
        origin, heading = current_pose(hist)
        return to_map_points(pts, origin, heading), (to_map_covariances(cov, heading) if self.uncertainty else None)


class _NumpyTrajectory:
    def __init__(self, doc: dict) -> None:
        from core.models.registry import model_class  # the analytic baselines import no torch

        self.model = model_class(doc["model"]).load_document(doc)

    def predict(self, rows: FrameRows, priors: dict) -> tuple[np.ndarray, np.ndarray | None]:
        pred = self.model.predict({"history": rows.history.columns}, HORIZON_STEPS)
        return pred.points, pred.covariances


class _OnnxClasses:
    """An intention model: probabilities over its candidate slots, renormalised as predict_classes does."""

    def __init__(self, name: str, graph: bytes, signature: dict, doc: dict) -> None:
        self.session = _ort_session(graph)
        self.history_steps = int(signature["inputs"][0]["shape"][1])
        points = int(doc["config"].get("lane_points", 10))
        self.build = (lambda f: exit_inputs(f["junction"])) if name == "junction_exit" else \
            (lambda f: lane_sequence_inputs(f["lane_sequence"], points))

    def probabilities(self, rows: FrameRows) -> np.ndarray:
        candidates, mask = self.build(rows.scene.features)
        (p,) = self.session.run(None, {"history": history_window(rows.history.columns, self.history_steps),
                                       "candidates": candidates, "mask": mask})
        p = p.astype(np.float64)
        total = p.sum(axis=1, keepdims=True)
        return np.divide(p, total, out=np.zeros_like(p), where=total > 0)


class _Generation:
    """Trajectories generated along each vehicle's intentions, ranked with the area's tuned θ."""

    def __init__(self, cost: dict, geom: LaneGeometry, step_s: float) -> None:
        self.weights = CostWeights(**cost["weights"])
        generation = cost["generation"]
        self.cfg = GenerationConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in generation.items()})
        self.geom, self.step_s = geom, step_s

    def predict(self, rows: FrameRows, priors: dict) -> tuple[np.ndarray, np.ndarray | None]:
        hist, scene = rows.history.columns, rows.scene
        states = states_from_history(hist, self.step_s, self.cfg)
        out = np.zeros((len(states), HORIZON_STEPS, 2))
        exit_p, seq_p = priors.get("junction_exit"), priors.get("lane_sequence")
        for i, state in enumerate(states):
            row = {k: v[i] for k, v in scene.labels.items()}
            intents = row_intentions(self.geom, state, row, scene.sequences, self.cfg,
                                     None if exit_p is None else exit_p[i], None if seq_p is None else seq_p[i])
            out[i] = generate(state, intents, self.weights, self.cfg).best[:HORIZON_STEPS]
        return out, None


class Predictor:
    def __init__(self, manifest: dict, runners: dict, intentions: dict, geom: LaneGeometry | None,
                 buffers: ObstacleBuffers) -> None:
        self.manifest, self.runners, self.intentions, self.geom, self.buffers = (
            manifest, runners, intentions, geom, buffers)
        self.label_config = LabelConfig()

    @classmethod
    def from_bundle(cls, path: Path | str, buffer_config: BufferConfig | None = None) -> Predictor:
        """Load a bundle whose hashes check out (a vehicle installs it with `fleetcast pull --install`,
        which verifies its signature first)."""
        manifest, files = read_verified_bundle(Path(path))
        runners: dict = {}
        intentions: dict = {}
        geom = None
        if manifest.get("map"):
            from core.maps.index import MapIndex
            from core.maps.io import load_map

            geom = lane_geometry(MapIndex(load_map(files[manifest["map"]["path"]])))
        for name, entry in manifest["models"].items():
            signature = entry.get("signature") or {}
            inputs = [i["name"] for i in signature.get("inputs", [])]
            if entry.get("output") == "trajectory" and entry.get("backend") == "onnx" and inputs == ["history"]:
                runners[name] = _OnnxTrajectory(files[entry["artifacts"]["model.onnx"]], signature)
            elif entry.get("output") == "trajectory" and name in _NUMPY_MODELS:
                runners[name] = _NumpyTrajectory(json.loads(files[entry["path"]]))
            elif name in ("junction_exit", "lane_sequence") and geom is not None and entry.get("backend") == "onnx":
                intentions[name] = _OnnxClasses(name, files[entry["artifacts"]["model.onnx"]], signature,
                                                json.loads(files[entry["path"]]))
        cost = manifest.get("trajectory_cost") or {}
        if geom is not None and cost.get("weights") and cost.get("generation"):
            runners["generation"] = _Generation(cost, geom, float(cost["generation"]["step_s"]))
        if not runners:
            raise BundleError("the bundle has no model this runtime can run", models=",".join(manifest["models"]))
        return cls(manifest, runners, intentions, geom, ObstacleBuffers(buffer_config))

    def model_for(self, type_code: int) -> str:
        kind = {VEHICLE: "vehicle", TYPE_CODES["pedestrian"]: "pedestrian"}.get(int(type_code), "other")
        for name in DEFAULT_DISPATCH[kind]:
            if name in self.runners:
                return name
        raise BundleError("no model of the bundle serves this obstacle type", type=kind)

    def observe(self, frame: PerceptionFrame) -> FrameRows:
        """Take a frame into the buffers; the model inputs of its obstacles."""
        self.buffers.add(frame)
        table = self.buffers.history_now()
        scene = None
        if self.geom is not None and len(table):
            # The scene features of a sample depend on that sample and the map only: the last sample of
            # each track is all frame_scene needs.
            tracks = {str(t): _last_sample(self.buffers.track(str(t))) for t in table.obstacle_ids}
            scene = frame_scene(tracks, self.geom, self.label_config)
        return FrameRows(table, scene)

    def run(self, name: str, rows: FrameRows) -> tuple[np.ndarray, np.ndarray | None]:
        """One model on a batch of rows: points (n, 80, 2) and covariances or None."""
        priors = {n: m.probabilities(rows) for n, m in self.intentions.items()} if name == "generation" else {}
        return self.runners[name].predict(rows, priors)

    def predict(self, frame: PerceptionFrame) -> list[ObstaclePrediction]:
        return self.predict_rows(self.observe(frame))

    def predict_rows(self, rows: FrameRows) -> list[ObstaclePrediction]:
        """The dispatched predictions of an observed frame's rows."""
        table = rows.history
        types = table.columns["type"]
        chosen = np.array([self.model_for(t) for t in types]) if len(table) else np.array([], str)
        out: list[ObstaclePrediction] = []
        for name in sorted(set(chosen.tolist())):
            idx = np.flatnonzero(chosen == name)
            points, covs = self.run(name, rows.take(idx))
            for k, r in enumerate(idx.tolist()):
                out.append(ObstaclePrediction(str(table.obstacle_ids[r]), name, points[k],
                                              None if covs is None else covs[k]))
        return out
