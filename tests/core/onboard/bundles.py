"""Bundles of untrained onboard models on the demo map, for the runtime's tests and its latency benchmark.

The networks' weights are drawn at random (and nudged off their zero-initialised output layers, which
would otherwise make the LSTM and pedestrian models exactly constant velocity): parity and latency do
not depend on how well a model learned, and no training is needed.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from core.bundles.archive import model_entries, write_bundle
from core.maps.json_format import dump_lane_graph_json
from core.models.constant_velocity import ConstantVelocityModel
from core.models.intentions.junction_exit import JunctionExitModel
from core.models.intentions.lane_sequence import LaneSequenceModel
from core.models.kalman import KalmanModel
from core.models.lstm.model import LSTMModel, SemanticLSTMUncertaintyModel
from core.models.neural import onnx_export
from core.models.pedestrian.model import PedestrianModel
from core.models.scene.model import SceneModel
from core.raster import RasterConfig, render_static_layer
from core.sim import demo_map
from core.trajectory.config import GenerationConfig
from core.trajectory.cost import APOLLO_DEFAULT

TINY = {"semantic_lstm_uncertainty": {"hidden": 16, "embed": 8, "raster_px": 64, "width_mult": 0.25, "map_dim": 8},
        "lstm": {"hidden": 16, "embed": 8},
        "pedestrian": {"hidden": 16, "embed": 8, "neighbour_hidden": 8, "heads": 2},
        "scene": {"hidden": 16, "heads": 2, "layers": 1}}
# Every model a default job trains, at its default size (the latency benchmark's bundle).
DEFAULT: dict[str, dict[str, Any]] = {"semantic_lstm_uncertainty": {}, "lstm": {}, "pedestrian": {},
                                      "junction_exit": {}, "lane_sequence": {}, "scene": {}}


def _nudge(net: torch.nn.Module, seed: int) -> None:
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=g))


def untrained_models(sizes: dict[str, dict[str, Any]]) -> dict[str, Any]:
    # Seeded: an unseeded draw made the parity tests' margins differ from run to run.
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        return _untrained_models(sizes)


def _untrained_models(sizes: dict[str, dict[str, Any]]) -> dict[str, Any]:
    models: dict[str, Any] = {"kalman": KalmanModel(), "constant_velocity": ConstantVelocityModel()}
    for i, (name, cls) in enumerate((("semantic_lstm_uncertainty", SemanticLSTMUncertaintyModel),
                                     ("lstm", LSTMModel), ("pedestrian", PedestrianModel),
                                     ("junction_exit", JunctionExitModel), ("lane_sequence", LaneSequenceModel),
                                     ("scene", SceneModel))):
        if name not in sizes:
            continue
        model = cls.from_overrides({**sizes[name], "device": "cpu"})
        _nudge(model.net, i)
        model.params["history_steps"] = 20
        if name in ("junction_exit", "lane_sequence", "scene"):
            model.params["signature"] = model.signature()
        elif name == "pedestrian":
            model.params.update(neighbours=8, neighbour_history_steps=20)
            model.params["signature"] = model.signature()
        else:
            model.params["signature"] = onnx_export.trajectory_signature(model)
        models[name] = model
    return models


def write_onboard_bundle(path: Path, models: dict[str, Any], generation: bool = True,
                         onboard: dict | None = None) -> Path:
    """A bundle on the demo map with its static layer (for the raster models), Apollo's cost weights
    (for generation) and, if given, a dispatch."""
    files, entries = model_entries(models, path.parent)
    config = RasterConfig()
    files["map.json"] = dump_lane_graph_json(demo_map())
    files["raster/static_layer.bin"] = render_static_layer(demo_map(), config).to_bytes()
    manifest: dict[str, Any] = {"area": "demo", "version": 1, "models": entries,
                                "map": {"path": "map.json", "format": "fleetcast-json"},
                                "raster": {"static_layer": "raster/static_layer.bin", "config": config.as_dict()}}
    if generation:
        manifest["trajectory_cost"] = {"source": "default", "weights": APOLLO_DEFAULT.as_dict(),
                                       "generation": dataclasses.asdict(GenerationConfig())}
    if onboard is not None:
        manifest["onboard"] = {"dispatch": onboard}
    write_bundle(path, manifest, files, {"metrics": {}})
    return path
