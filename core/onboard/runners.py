"""The models a bundle runs onboard, each on a batch of one frame's rows (core/onboard/rows.py).

- ONNX trajectory models (LSTM, semantic map + LSTM with and without uncertainty, pedestrian): their
  inputs are named by the bundle's signature and built by the functions training used
  (core.models.inputs, core.models.pedestrian.inputs, and core.raster.render_raster for the map);
- the analytic baselines (Kalman filter, constant velocity) in numpy;
- the intention models (exit, lane sequence) through ONNX, as priors for
- trajectory generation along the intentions, ranked with the area's tuned θ (core.trajectory);
- the scene model through ONNX, one batch of the frame's rows, each with its neighbours and the map's
  polylines (core.models.scene.inputs), K modes with probabilities.
Direct predictions are extended to 8 s with core.models.extension, the evaluation stage's function.
Every runner returns a core.models.base.TrajectoryPrediction of 80 points per row.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from core.errors import BundleError
from core.labels.lane_geometry import LaneGeometry
from core.logs.contract import TYPE_CODES
from core.models.base import TrajectoryPrediction
from core.models.extension import extend
from core.models.inputs import (
    current_pose,
    gaussian_covariances,
    history_inputs,
    raster_inputs,
    to_map_covariances,
    to_map_points,
)
from core.models.intentions.inputs import history_window
from core.models.onnx_session import ort_session
from core.models.pedestrian.inputs import neighbour_inputs
from core.models.registry import family, model_class
from core.models.scene.inputs import FEED_NAMES
from core.models.scene.outputs import to_prediction
from core.onboard.rows import FrameRows
from core.raster.config import RasterConfig
from core.raster.render import render_raster
from core.raster.static_layer import StaticLayer
from core.trajectory.config import GenerationConfig
from core.trajectory.cost import CostWeights
from core.trajectory.generate import candidates_batch, posterior
from core.trajectory.intentions import row_intentions
from core.trajectory.state import states_from_history

HORIZON_STEPS = 80  # 8 s at 0.1 s


class Rasterizer:
    """The area's static layer and raster config from the bundle: render_raster, the training function."""

    def __init__(self, static: StaticLayer, config: RasterConfig) -> None:
        self.static, self.config = static, config
        self._sized: dict[int, RasterConfig] = {}

    def images(self, rows: FrameRows, px: int) -> np.ndarray:
        """(n, px, px, 3) uint8, each row's raster around it at its frame."""
        if rows.agents is None:
            raise BundleError("a raster model ran on rows without their frame's agents")
        cfg = self._sized.get(px)
        if cfg is None:
            cfg = self._sized[px] = dataclasses.replace(self.config, output_px=px)
        out = np.empty((len(rows), px, px, 3), np.uint8)
        for i, (agents, index) in enumerate(rows.agents):
            out[i] = render_raster(self.static, agents, index, cfg).image
        return out


class OnnxTrajectory:
    """A learned trajectory model: its inputs by the signature's names, 3 s out, extended to 8 s."""

    def __init__(self, name: str, graph: bytes, signature: dict, rasterizer: Rasterizer | None,
                 threads: int | None = None) -> None:
        self.name, self.session = name, ort_session(graph, threads)
        self.inputs = [i["name"] for i in signature["inputs"]]
        self.raster_px = next((int(i["shape"][2]) for i in signature["inputs"] if i["name"] == "raster"), None)
        if self.raster_px is not None and rasterizer is None:
            raise BundleError("the bundle's raster model needs the area's static layer, which it lacks", model=name)
        self.rasterizer = rasterizer
        out = signature["outputs"][0]
        self.uncertainty = len(out["channels"]) == 5
        self.step_s = float(out["step_s"])

    def feeds(self, rows: FrameRows) -> dict[str, np.ndarray]:
        feeds = {"history": history_inputs(rows.history.columns)}
        if "raster" in self.inputs:
            feeds["raster"] = raster_inputs(self.rasterizer.images(rows, self.raster_px))
        if "neighbours" in self.inputs:
            if rows.pedestrian is None:
                raise BundleError("the pedestrian model ran on rows without their neighbourhood", model=self.name)
            feeds["neighbours"], feeds["neighbour_mask"] = neighbour_inputs(rows.pedestrian)
        return feeds

    def predict(self, rows: FrameRows, priors: dict) -> TrajectoryPrediction:
        hist = rows.history.columns
        (out,) = self.session.run(None, self.feeds(rows))
        out = out.astype(np.float64)
        cov = gaussian_covariances(out[..., 2:4], out[..., 4]) if self.uncertainty else None
        pts, cov = extend(out[..., :2], cov, self.step_s, HORIZON_STEPS, hist["type"] != TYPE_CODES["pedestrian"])
        origin, heading = current_pose(hist)
        return TrajectoryPrediction(to_map_points(pts, origin, heading), self.step_s,
                                    to_map_covariances(cov, heading) if self.uncertainty else None)


class OnnxScene:
    """The scene model: each row's scene (FrameRows.scene_rows, selected among all of the frame's
    obstacles) into the ONNX inputs, K modes out, most probable first, extended to 8 s."""

    def __init__(self, name: str, graph: bytes, signature: dict, doc: dict, threads: int | None = None) -> None:
        self.name, self.session = name, ort_session(graph, threads)
        self.config = doc["config"]
        self.step_s = float(signature["outputs"][0]["step_s"])
        graph_inputs = tuple(i.name for i in self.session.get_inputs())
        if graph_inputs != FEED_NAMES:
            # A bundle trained before the lane pieces were shared takes per-target lane points.
            raise BundleError("the scene model's graph takes other inputs than this runtime builds; retrain the "
                              "area's bundle", model=name, graph=",".join(graph_inputs), runtime=",".join(FEED_NAMES))

    def predict(self, rows: FrameRows, priors: dict) -> TrajectoryPrediction:
        if rows.scene_rows is None:
            raise BundleError("the scene model ran on rows without their scene inputs", model=self.name)
        sr = rows.scene_rows
        modes, probs = self.session.run(None, sr.feeds())
        return to_prediction(modes.astype(np.float64), probs.astype(np.float64), sr.origin, sr.heading,
                             rows.history.columns["type"] != TYPE_CODES["pedestrian"], self.step_s, HORIZON_STEPS)


class NumpyTrajectory:
    def __init__(self, doc: dict) -> None:
        # The analytic families' modules import no torch.
        self.model = model_class(doc["model"]).load_document(doc)

    def predict(self, rows: FrameRows, priors: dict) -> TrajectoryPrediction:
        return self.model.predict({"history": rows.history.columns}, HORIZON_STEPS)


class OnnxClasses:
    """An intention model: probabilities over its candidate slots, renormalised as predict_classes does."""

    def __init__(self, name: str, graph: bytes, signature: dict, doc: dict, threads: int | None = None) -> None:
        self.session = ort_session(graph, threads)
        self.history_steps = int(signature["inputs"][0]["shape"][1])
        self.build, self.config = family(name).candidate_builder(), doc["config"]

    def probabilities(self, rows: FrameRows) -> np.ndarray:
        candidates, mask = self.build(rows.scene.features, self.config)
        (p,) = self.session.run(None, {"history": history_window(rows.history.columns, self.history_steps),
                                       "candidates": candidates, "mask": mask})
        p = p.astype(np.float64)
        total = p.sum(axis=1, keepdims=True)
        return np.divide(p, total, out=np.zeros_like(p), where=total > 0)


class Generation:
    """Trajectories generated along each vehicle's intentions, ranked with the area's tuned θ."""

    def __init__(self, cost: dict, geom: LaneGeometry) -> None:
        self.weights = CostWeights(**cost["weights"])
        generation = cost["generation"]
        self.cfg = GenerationConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in generation.items()})
        self.geom, self.step_s = geom, float(generation["step_s"])

    def predict(self, rows: FrameRows, priors: dict) -> TrajectoryPrediction:
        hist, scene = rows.history.columns, rows.scene
        states = states_from_history(hist, self.step_s, self.cfg)
        exit_p, seq_p = priors.get("junction_exit"), priors.get("lane_sequence")
        intents = [row_intentions(self.geom, state, {k: v[i] for k, v in scene.labels.items()}, scene.sequences,
                                  self.cfg, None if exit_p is None else exit_p[i], None if seq_p is None else seq_p[i])
                   for i, state in enumerate(states)]
        # The ego's plan enters the collision term, as in tuning and evaluation (core.pipeline.indirect).
        plans = [None] * len(states) if rows.ego_plan is None else \
            [plan if np.isfinite(plan[:, 0]).any() else None for plan in rows.ego_plan]
        out = np.zeros((len(states), HORIZON_STEPS, 2))
        for i, cands in enumerate(candidates_batch(states, intents, self.cfg, plans, full=False)):
            out[i] = posterior(cands, self.weights, self.cfg.top_k).best[:HORIZON_STEPS]
        return TrajectoryPrediction(out, self.step_s)
