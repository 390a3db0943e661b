"""`Predictor.from_bundle(path).predict(frame, ego, plan)`: a bundle's models run on board, frame by frame.

Per frame (docs/onboard.md):
1. the frame goes into the per-obstacle buffers (core/onboard/history.py) and the current `history`
   rows are built from them with the training function;
2. with the bundle's map: each obstacle's scene (lane, candidate lane sequences, exits, scenario) and
   priority against the ego's pose and plan, with the annotation's own functions (core/onboard/scene.py);
   the `pedestrian` neighbourhood, the frame's agents for the rasterizer and the scene model's
   neighbours and polylines, where a model needs them;
3. each obstacle gets the model of its role (core/onboard/dispatch.py: type and priority) from the
   bundle's declarative dispatch; the rows of one model are batched;
4. direct predictions are extended to 8 s (core.models.extension); generated ones reach 8 s.
"""

from __future__ import annotations

import dataclasses
import json
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.bundles.archive import read_verified_bundle
from core.errors import BundleError
from core.features.history import HistoryConfig, current_history
from core.features.pedestrian import PedestrianNeighbourhoodConfig, current_pedestrian_neighbourhood
from core.labels.classes import Priority
from core.labels.config import LabelConfig
from core.labels.lane_geometry import LaneGeometry, lane_geometry
from core.logs.contract import TYPE_CODES, DriveLog, EgoPose, PerceptionFrame, PlannedTrajectory
from core.logs.tracks import Track
from core.models.base import TrajectoryPrediction
from core.models.registry import MODEL_NAMES, NUMPY_TRAJECTORY, ONNX_INTENTION, ONNX_SCENE, ONNX_TRAJECTORY, family
from core.models.scene.inputs import MapPolylines, map_polylines, scene_rows
from core.onboard.dispatch import DispatchConfig, role_of
from core.onboard.history import BufferConfig, ObstacleBuffers
from core.onboard.rows import FrameRows
from core.onboard.runners import (
    HORIZON_STEPS,
    Generation,
    NumpyTrajectory,
    OnnxClasses,
    OnnxScene,
    OnnxTrajectory,
    Rasterizer,
)
from core.onboard.scene import frame_scene
from core.raster.agents import agents_from_tracks
from core.raster.config import RasterConfig
from core.raster.static_layer import StaticLayer
from core.trajectory.ego_plan import plan_positions

__all__ = ["HORIZON_STEPS", "VEHICLE", "ObstaclePrediction", "Predictor"]

VEHICLE = TYPE_CODES["vehicle"]


@dataclass(slots=True)
class ObstaclePrediction:
    track_id: str
    model: str
    points: np.ndarray  # (80, 2) map frame, 0.1 s to 8 s
    covariances: np.ndarray | None  # (80, 2, 2)
    probability: float = 1.0  # of `points`: the most probable mode's, 1 for a single-trajectory model
    role: str = ""  # core.onboard.dispatch.ROLES
    modes: np.ndarray | None = None  # (K, 80, 2) a multi-modal model's trajectories, most probable first
    mode_probabilities: np.ndarray | None = None  # (K,)


def _last_sample(track: Track) -> Track:
    return Track(track.track_id, track.type, *(np.asarray(getattr(track, f))[-1:] for f in
                                                 ("timestamps_ns", "x", "y", "heading", "vx", "vy", "length", "width")))


def _section(manifest: dict, name: str, cls: type) -> Any:
    """A job config section the bundle was built with (labels, history, pedestrian), else the default."""
    doc = (manifest.get("config") or {}).get(name) or {}
    known = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in doc.items() if k in known})


@dataclass(slots=True)
class _Loaded:
    runners: dict
    intentions: dict
    geom: LaneGeometry | None
    rasterizer: Rasterizer | None
    polylines: MapPolylines | None = None  # the map as the scene model reads it, where it runs


def _load_models(manifest: dict, files: dict[str, bytes], threads: int | None) -> _Loaded:
    geom = rasterizer = graph = polylines = None
    if manifest.get("map"):
        from core.maps.index import MapIndex
        from core.maps.io import load_map

        graph = load_map(files[manifest["map"]["path"]])
        geom = lane_geometry(MapIndex(graph))
    raster = manifest.get("raster")
    if raster:
        rasterizer = Rasterizer(StaticLayer.from_bytes(files[raster["static_layer"]]),
                                RasterConfig.from_dict(raster["config"]))
    runners: dict = {}
    intentions: dict = {}
    for name, entry in manifest["models"].items():
        signature = entry.get("signature") or {}
        inputs = {i["name"] for i in signature.get("inputs", [])}
        onnx = entry.get("backend") == "onnx"
        # How the registry says the family runs on board; a family this release does not know is left out.
        kind = family(name).onboard if name in MODEL_NAMES else None
        if kind == ONNX_TRAJECTORY and entry.get("output") == "trajectory" and onnx and "history" in inputs:
            if "raster" in inputs and rasterizer is None:
                continue  # a bundle from before rasters were bundled: its raster model cannot run here
            # A raster model runs beside the main thread (Predictor.predict_rows): one core fewer for it.
            own = max(1, threads - 1) if threads and "raster" in inputs else threads
            runners[name] = OnnxTrajectory(name, files[entry["artifacts"]["model.onnx"]], signature, rasterizer,
                                           own)
        elif kind == NUMPY_TRAJECTORY and entry.get("output") == "trajectory":
            runners[name] = NumpyTrajectory(json.loads(files[entry["path"]]))
        elif kind == ONNX_SCENE and entry.get("output") == "trajectory" and onnx:
            doc = json.loads(files[entry["path"]])
            runners[name] = OnnxScene(name, files[entry["artifacts"]["model.onnx"]], signature, doc, threads)
            if graph is not None and doc.get("params", {}).get("map", True):
                polylines = map_polylines(graph, doc["config"]["lane_piece_m"], doc["config"]["lane_points"])
        elif kind == ONNX_INTENTION and geom is not None and onnx:
            intentions[name] = OnnxClasses(name, files[entry["artifacts"]["model.onnx"]], signature,
                                           json.loads(files[entry["path"]]), threads)
    cost = manifest.get("trajectory_cost") or {}
    if geom is not None and cost.get("weights") and cost.get("generation"):
        runners["generation"] = Generation(cost, geom)
    if not runners:
        raise BundleError("the bundle has no model this runtime can run", models=",".join(manifest["models"]))
    return _Loaded(runners, intentions, geom, rasterizer, polylines)


class Predictor:
    def __init__(self, manifest: dict, loaded: _Loaded, buffers: ObstacleBuffers) -> None:
        self.manifest, self.buffers = manifest, buffers
        self.runners, self.intentions = loaded.runners, loaded.intentions
        self.geom, self.rasterizer, self.polylines = loaded.geom, loaded.rasterizer, loaded.polylines
        onboard = manifest.get("onboard") or {}
        self.dispatch_config = DispatchConfig.from_dict(onboard["dispatch"]) if "dispatch" in onboard \
            else DispatchConfig()
        self.dispatch = self.dispatch_config.resolve(set(self.runners))
        self.label_config = _section(manifest, "labels", LabelConfig)
        self.history_config = buffers.history
        self._pool: ThreadPoolExecutor | None = None
        # A vehicle builds the inputs of the models it dispatches only; replay, which measures every
        # model on every window, asks for all of them (inputs_for_every_model).
        self._inputs_for({self.runners[name] for name in set(self.dispatch.values())})

    def inputs_for_every_model(self) -> None:
        """From the next frame on, build every runner's inputs, not only the dispatched ones'."""
        self._inputs_for(set(self.runners.values()))

    def _inputs_for(self, runners: set) -> None:
        self.pedestrian_config = _section(self.manifest, "pedestrian", PedestrianNeighbourhoodConfig) if any(
            "neighbours" in getattr(r, "inputs", ()) for r in runners) else None
        self.needs_agents = any(getattr(r, "raster_px", None) for r in runners)
        self.scene_config = next((r.config for r in runners if isinstance(r, OnnxScene)), None)
        # Lanes, candidate sequences and exits feed generation (and the intention models it asks) only.
        self.full_scene = any(isinstance(r, Generation) for r in runners)

    def _background(self) -> ThreadPoolExecutor:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="fleetcast-raster-model")
        return self._pool

    @classmethod
    def from_bundle(cls, path: Path | str, buffer_config: BufferConfig | None = None,
                    threads: int | None = None) -> Predictor:
        """Load a bundle whose hashes check out (a vehicle installs it with `fleetcast pull --install`,
        which verifies its signature first). `threads`: onnxruntime's intra-op threads (default: its own)."""
        manifest, files = read_verified_bundle(Path(path))
        loaded = _load_models(manifest, files, threads)
        buffers = ObstacleBuffers(buffer_config, _section(manifest, "history", HistoryConfig))
        return cls(manifest, loaded, buffers)

    def observe(self, frame: PerceptionFrame, ego: EgoPose | None = None,
                plan: PlannedTrajectory | None = None) -> FrameRows:
        """Take a frame, with the ego's latest pose and plan, into the buffers; the model inputs of its
        obstacles."""
        self.buffers.add(frame)
        tracks = self.buffers.current_tracks()
        table = current_history("onboard", tracks, self.history_config)
        rows = FrameRows(table)
        if self.geom is not None and len(table):
            # The scene of a sample depends on that sample, the map and the ego only: each track's last
            # sample is all frame_scene needs.
            last = {t: _last_sample(tr) for t, tr in tracks.items()}
            rows.scene = frame_scene(last, self.geom, self.label_config, ego, plan, self.full_scene)
        if self.pedestrian_config is not None:
            rows.pedestrian = current_pedestrian_neighbourhood(tracks, self.pedestrian_config)
        generation = self.runners.get("generation")
        if generation is not None and plan is not None and len(table):
            cfg = generation.cfg
            ahead = plan_positions(DriveLog([], plans=[plan]), np.array([frame.timestamp_ns]), cfg.step_s, cfg.steps,
                                   self.label_config.plan_max_age_s)
            if ahead is not None:
                rows.ego_plan = np.repeat(ahead, len(table), axis=0)
        if self.scene_config is not None:
            c = self.scene_config
            n = len(table)
            rows.scene_rows = scene_rows(table.columns, np.arange(n), np.zeros(n, np.int64), self.polylines,
                                         c["agents"], c["agent_radius_m"], c["lanes"], c["lane_radius_m"],
                                         c["lane_points"])
        if self.needs_agents:
            c = self.rasterizer.config
            agents = agents_from_tracks(tracks, int(frame.timestamp_ns), c.history_s, c.step_s, c.max_gap_s)
            rows.agents = np.empty(len(table), object)
            for i, track_id in enumerate(table.obstacle_ids.tolist()):
                rows.agents[i] = (agents, agents.index(str(track_id)))
        return rows

    def run(self, name: str, rows: FrameRows) -> TrajectoryPrediction:
        """One model on a batch of rows: points (n, 80, 2), and covariances or modes where it gives them."""
        priors = {n: m.probabilities(rows) for n, m in self.intentions.items()} if name == "generation" else {}
        return self.runners[name].predict(rows, priors)

    def roles(self, rows: FrameRows) -> np.ndarray:
        types = rows.history.columns["type"]
        priority = rows.scene.labels["priority"] if rows.scene is not None else \
            np.full(len(types), int(Priority.NORMAL))
        return np.array([role_of(int(t), int(p)) for t, p in zip(types, priority, strict=True)], dtype=object)

    def predict(self, frame: PerceptionFrame, ego: EgoPose | None = None,
                plan: PlannedTrajectory | None = None) -> list[ObstaclePrediction]:
        return self.predict_rows(self.observe(frame, ego, plan))

    def predict_rows(self, rows: FrameRows) -> list[ObstaclePrediction]:
        """The dispatched predictions of an observed frame's rows, one batch per model.

        The raster models (the CNN, the costliest run of a frame) run on a second thread while this one
        generates and runs the rest: onnxruntime and OpenCV release the GIL, so on two cores the
        frame takes about the longer of the two instead of their sum (bench/onboard.py)."""
        table = rows.history
        roles = self.roles(rows) if len(table) else np.array([], object)
        chosen = np.array([self.dispatch[r] for r in roles], dtype=object)
        names = sorted(set(chosen.tolist()))
        batches = {name: np.flatnonzero(chosen == name) for name in names}
        pending = {name: self._background().submit(self.run, name, rows.take(batches[name]))
                   for name in names if getattr(self.runners[name], "raster_px", None)}
        results = {name: self.run(name, rows.take(batches[name])) for name in names if name not in pending}
        results.update({name: future.result() for name, future in pending.items()})
        out: list[ObstaclePrediction] = []
        for name in names:
            idx = batches[name]
            pred = results[name]
            for k, r in enumerate(idx.tolist()):
                probs = None if pred.probabilities is None else pred.probabilities[k]
                out.append(ObstaclePrediction(
                    str(table.obstacle_ids[r]), name, pred.points[k],
                    None if pred.covariances is None else pred.covariances[k],
                    1.0 if probs is None else float(probs[0]), str(roles[r]),
                    None if pred.modes is None else pred.modes[k], probs))
        return out
