"""The pedestrian model on small synthetic scenes: it learns what constant velocity cannot, predicts for
pedestrians only, survives empty neighbourhoods, exports to ONNX with parity, and trains reproducibly."""

from __future__ import annotations

import math

import numpy as np
import onnx
import pytest
import torch

from core.errors import ConfigError
from core.evaluation.metrics import horizon_metrics
from core.evaluation.pedestrian_protocol import SceneTables, stack_windows, window_rows
from core.features.annotate import AnnotateConfig, annotate_tracks
from core.features.history import extract_history
from core.features.pedestrian import extract_pedestrian_neighbourhood
from core.models.base import TrainingData
from core.models.constant_velocity import ConstantVelocityModel
from core.models.inputs import history_inputs
from core.models.onnx_session import run_onnx
from core.models.pedestrian.inputs import neighbour_inputs
from core.models.pedestrian.model import (
    PedestrianConfig,
    PedestrianModel,
    PedestrianNet,
    masked_distance,
)
from tests.support import ArrayTrack

STEP_NS = 100_000_000
TINY = dict(hidden=16, embed=8, neighbour_hidden=8, heads=2, batch_size=32, device="cpu", validation_fraction=0.0)


def arc_scene(seed: int, people: int, vehicle: bool = False, spacing_m: float = 60.0) -> TrainingData:
    """People walking circular arcs (1-1.8 m/s, turning 0.3-0.6 rad/s either way) far apart from each
    other: constant velocity overshoots the turn, and the turn is visible in the 2 s history."""
    rng = np.random.default_rng(seed)
    stamps = np.arange(61, dtype=np.int64) * STEP_NS
    t = stamps / 1e9
    tracks = {}
    for i in range(people):
        speed, omega = rng.uniform(1.0, 1.8), rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.6)
        h = rng.uniform(-math.pi, math.pi) + omega * t
        x = i * spacing_m + speed / omega * (np.sin(h) - np.sin(h[0]))
        y = -speed / omega * (np.cos(h) - np.cos(h[0]))
        tracks[f"p{i}"] = ArrayTrack(stamps, x, y, h, speed * np.cos(h), speed * np.sin(h), "pedestrian", 0.5, 0.5)
    if vehicle:
        tracks["car"] = ArrayTrack(stamps, 5.0 + 10.0 * t, np.full(61, 3.0), np.zeros(61),
                                   np.full(61, 10.0), np.zeros(61), "vehicle", 4.5, 1.8)
    scene = SceneTables("arcs", extract_history("arcs", tracks), extract_pedestrian_neighbourhood("arcs", tracks),
                        annotate_tracks("arcs", tracks, AnnotateConfig(horizon_s=3.0)))
    return stack_windows([scene], window_rows(1, 2), 0.1)


@pytest.fixture(scope="module")
def trained() -> tuple[PedestrianModel, TrainingData]:
    torch.set_num_threads(1)
    model = PedestrianModel(PedestrianConfig(epochs=12, learning_rate=1e-2, **TINY))
    model.fit(arc_scene(0, 12))
    return model, arc_scene(1, 6, vehicle=True, spacing_m=3.0)


def ade_3s(points: np.ndarray, data: TrainingData) -> float:
    return horizon_metrics(points, data.future_xy, data.future_valid, 3.0, 0.1).ade_m


def test_learns_the_turn_that_constant_velocity_misses(trained):
    model, test = trained
    history = model.params["fit"]["history"]
    assert history[-1]["train_loss"] < 0.5 * history[0]["train_loss"]
    peds = test.take(np.flatnonzero(model.applies_to(test)))
    learned = ade_3s(model.predict_data(peds, 30).points, peds)
    cv = ade_3s(ConstantVelocityModel().predict_data(peds, 30).points, peds)
    assert learned < 0.6 * cv, (learned, cv)


def test_predicts_for_pedestrians_only(trained):
    model, test = trained
    types = test.features["history"]["type"]
    assert (model.applies_to(test) == (types == 1)).all() and (types == 0).any()
    points = model.predict_data(test, 30).points
    assert np.isnan(points[types == 0]).all()
    assert np.isfinite(points[types == 1]).all()


def test_fit_ignores_vehicle_rows():
    data = arc_scene(2, 2, vehicle=True)
    model = PedestrianModel(PedestrianConfig(epochs=1, **TINY))
    model.fit(data)
    peds = int((data.features["history"]["type"] == 1).sum())
    assert model.params["fit"]["samples"] == peds - 2  # less each person's last sample (no future)


def test_masked_neighbour_slots_do_not_matter_and_empty_rows_stay_finite():
    torch.manual_seed(0)
    net = PedestrianNet(steps=5, hidden=8, embed=4, neighbour_hidden=4, heads=2, cv_residual=False).eval()
    g = torch.Generator().manual_seed(1)
    history, neighbours = torch.rand(3, 20, 6, generator=g), torch.rand(3, 4, 20, 7, generator=g)
    mask = torch.tensor([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    with torch.no_grad():
        base = net(history, neighbours, mask)
        masked = neighbours.clone()
        masked[:, 2:] += 5.0  # slots no row uses
        masked[1] += 5.0  # the row with nobody around
        same = net(history, masked, mask)
        used = neighbours.clone()
        used[0, 0] += 5.0
        changed = net(history, used, mask)
    assert torch.isfinite(base).all()
    torch.testing.assert_close(same, base, rtol=0, atol=0)
    assert not torch.allclose(changed[0], base[0]) and torch.equal(changed[1:], base[1:])


def test_row_without_neighbours_predicts_finite_values(trained):
    model, test = trained
    peds = test.take(np.flatnonzero(model.applies_to(test))[:4])
    for k in ("neighbour_xy", "neighbour_valid"):
        peds.features["pedestrian"][k][:] = 0
    peds.features["pedestrian"]["neighbour_type"][:] = -1
    assert np.isfinite(model.predict_data(peds, 30).points).all()


def test_onnx_matches_torch(trained):
    model, test = trained
    files = model.artifacts()
    graph = onnx.load_from_string(files["model.onnx"])
    sig = model.params["signature"]
    assert [i.name for i in graph.graph.input] == [i["name"] for i in sig["inputs"]]
    peds = test.take(np.flatnonzero(model.applies_to(test))[:5])  # not the export's batch of 2
    neighbours, mask = neighbour_inputs(peds.features["pedestrian"])
    mask[0] = 0.0  # one row with nobody around
    history = history_inputs(peds.features["history"])
    assert list(neighbours.shape[1:]) == sig["inputs"][1]["shape"][1:]
    [onnx_out] = run_onnx(files["model.onnx"], {"history": history, "neighbours": neighbours, "neighbour_mask": mask})
    torch_out = model.predict_obstacle_frame(history, neighbours, mask)
    assert onnx_out.shape == (5, 30, 2)
    np.testing.assert_allclose(onnx_out, torch_out, atol=1e-4, rtol=0)


def test_artifacts_round_trip_gives_identical_predictions(trained):
    model, test = trained
    loaded = PedestrianModel(model.config, model.params)
    before = loaded.predict_data(test, 30).points
    loaded.load_artifacts(model.artifacts())
    after = loaded.predict_data(test, 30).points
    np.testing.assert_array_equal(after, model.predict_data(test, 30).points)
    assert not np.array_equal(np.nan_to_num(before), np.nan_to_num(after))  # the load did something


def test_seeded_fit_is_reproducible():
    data = arc_scene(3, 3)

    def fitted(seed: int) -> dict[str, torch.Tensor]:
        model = PedestrianModel(PedestrianConfig(epochs=2, seed=seed, max_train_samples=64, **TINY))
        torch.manual_seed(seed + 123)  # global state must not matter
        model.fit(data)
        return model.net.state_dict()

    a, b, other = fitted(7), fitted(7), fitted(8)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert any(not torch.equal(a[k], other[k]) for k in a)


def test_warm_start_needs_the_same_architecture(trained):
    model, _ = trained
    assert PedestrianModel(PedestrianConfig(epochs=3, **TINY)).warm_start_from(model)
    assert not PedestrianModel(PedestrianConfig(**{**TINY, "hidden": 32})).warm_start_from(model)


def test_config_is_validated():
    with pytest.raises(ConfigError, match="multiple of heads"):
        PedestrianConfig(hidden=10, heads=4)
    with pytest.raises(ConfigError, match="neighbour_hidden"):
        PedestrianModel.from_overrides({"neighbour_hidden": 0})
    with pytest.raises(ConfigError, match="loss"):
        PedestrianConfig(loss="huber")


def test_distance_loss_is_the_mean_euclidean_error_over_valid_steps():
    pred = torch.zeros(1, 3, 2)
    target = torch.tensor([[[30.0, 40.0], [0.0, 10.0], [99.0, 99.0]]])  # 50 m, 10 m, masked out
    valid = torch.tensor([[True, True, False]])
    assert math.isclose(float(masked_distance(pred, target, valid)), (5.0 + 1.0) / 2, rel_tol=1e-6)  # m / 10
