import numpy as np
import pytest

from core.errors import ConfigError
from core.models.base import TrainingData
from core.models.constant_velocity import ConstantVelocityModel
from core.models.kalman import KalmanModel, estimate_measurement_noise
from core.models.registry import model_class


def _history(n: int, h: int, v: np.ndarray, noise: float = 0.0, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = (np.arange(h) - (h - 1)) * 0.1
    xy = t[None, :, None] * v[:, None, :] + rng.normal(0, noise, (n, h, 2))
    return {"history_xy": xy, "history_valid": np.ones((n, h), bool), "velocity": v.copy(),
            "heading": np.zeros(n), "size": np.ones((n, 2)), "type": np.zeros(n, np.int8)}


def test_constant_velocity_extrapolates_exactly():
    v = np.array([[1.0, 0.0], [0.0, -2.0]])
    pred = ConstantVelocityModel().predict({"history": _history(2, 5, v)}, 30).points
    np.testing.assert_allclose(pred[0, -1], [3.0, 0.0])
    np.testing.assert_allclose(pred[1, 9], [0.0, -2.0])


def test_finite_difference_velocity_ignores_a_wrong_perceived_velocity():
    h = _history(1, 5, np.array([[1.0, 0.0]]))
    h["velocity"] = np.array([[9.0, 9.0]])
    model = ConstantVelocityModel.from_overrides({"velocity_source": "finite_difference"})
    np.testing.assert_allclose(model.predict({"history": h}, 10).points[0, -1], [1.0, 0.0], atol=1e-9)


def test_kalman_recovers_velocity_from_noisy_positions_and_grows_uncertainty():
    v = np.tile([[5.0, 1.0]], (200, 1))
    h = _history(200, 20, v, noise=0.05)
    h["velocity"] = np.zeros_like(v)  # the filter must find the velocity from positions alone
    model = KalmanModel.from_overrides({"measurement_noise": 0.0025, "initial_velocity_variance": 100.0})
    pred = model.predict({"history": h}, 30)
    err = np.linalg.norm(pred.points[:, -1] - np.array([15.0, 3.0]), axis=-1)
    assert np.median(err) < 0.6
    var = pred.covariances[0, :, 0, 0]
    assert np.all(np.diff(var) > 0)


def test_measurement_noise_estimate_is_close_to_the_planted_noise():
    v = np.tile([[3.0, 0.0]], (500, 1))
    sigma = 0.1
    est = estimate_measurement_noise(**{k: _history(500, 20, v, noise=sigma)[k]
                                        for k in ("history_xy", "history_valid")})
    assert est == pytest.approx(sigma**2, rel=0.15)


def test_fit_export_load_round_trip(tmp_path):
    v = np.tile([[3.0, 0.0]], (50, 1))
    h = _history(50, 20, v, noise=0.05)
    data = TrainingData({"history": h}, np.zeros((50, 30, 2)), np.ones((50, 30), bool), 0.1)
    model = KalmanModel()
    model.fit(data)
    path = model.export(tmp_path / "kf.json")
    import json

    loaded = model_class("kalman").load_document(json.loads(path.read_text()))
    a = model.predict({"history": h}, 10).points
    np.testing.assert_array_equal(a, loaded.predict({"history": h}, 10).points)


def test_unknown_model_and_unknown_config_key_are_named():
    with pytest.raises(ConfigError, match="unknown model 'lstm9'"):
        model_class("lstm9")
    with pytest.raises(ConfigError, match="process_nois"):
        KalmanModel.from_overrides({"process_nois": 1.0})
