import numpy as np
import pytest

from core.errors import ConfigError
from core.features.history import to_obstacle_frame
from core.models.base import TrainingData
from core.models.registry import BASELINES
from core.pipeline.config import config_from_dict, config_hash, job_config
from core.pipeline.steps import build_models, evaluate_models, tune_models


def test_overrides_round_trip_and_change_the_hash():
    cfg = job_config(["kalman"], {"evaluation": {"stride_steps": 5}, "models": {"kalman": {"process_noise": 2.0}}})
    again = config_from_dict(cfg.as_dict())
    assert again == cfg
    assert config_hash(cfg.as_dict()) != config_hash(job_config(["kalman"], None).as_dict())


@pytest.mark.parametrize("overrides, needle", [
    ({"annotat": {}}, "unknown config section"),
    ({"history": {"history_stepz": 3}}, "history_stepz"),
    ({"annotate": {"step_s": 0.2}}, "must equal annotate.step_s"),
    ({"annotate": {"horizon_s": 2.0}}, "exceed annotate.horizon_s"),
    ({"tune": {"kalman_process_noise_grid": []}}, "non-empty list"),
    ({"annotate": {"step_s": "0.1"}}, "must be a number"),
    ({"models": {"kalman": {"q": 1}}}, "'q'"),
])
def test_bad_overrides_are_named(overrides, needle):
    with pytest.raises(ConfigError, match=needle):
        job_config(None, overrides)


def _manoeuvring_data(n: int = 300, seed: int = 0) -> TrainingData:
    """Vehicles that accelerate: a KF that adapts fast (high process noise) tracks them better."""
    rng = np.random.default_rng(seed)
    v0 = rng.uniform(2, 10, (n, 1))
    acc = rng.uniform(-2, 2, (n, 1))
    t_hist = (np.arange(20) - 19) * 0.1
    x_hist = v0 * t_hist + 0.5 * acc * t_hist**2
    t_fut = np.arange(1, 81) * 0.1
    x_fut = v0 * t_fut + 0.5 * acc * t_fut**2
    hist = np.stack([x_hist, np.zeros_like(x_hist)], axis=-1)
    fut = np.stack([x_fut, np.zeros_like(x_fut)], axis=-1)
    h = {"history_xy": hist, "history_valid": np.ones((n, 20), bool), "velocity": np.c_[v0 - 1.0, np.zeros(n)],
         "heading": np.zeros(n), "size": np.ones((n, 2)), "type": np.zeros(n, np.int8)}
    return TrainingData({"history": h}, fut, np.ones((n, 80), bool), 0.1)


def test_tuning_picks_the_grid_point_with_the_lowest_ade_and_reports_the_grid():
    cfg = job_config(None, {"tune": {"kalman_process_noise_grid": [0.001, 1.0, 1000.0]},
                            "models": {"kalman": {"measurement_noise": 0.0001}}})
    models = build_models(cfg)
    report = tune_models(cfg, models, _manoeuvring_data())["kalman"]
    best = min(report["grid"], key=lambda g: g["ade_m"])
    assert report["chosen"] == best["process_noise"] == models["kalman"].params["process_noise"]
    assert report["at_grid_edge"] == (best["process_noise"] in (0.001, 1000.0))
    assert len({g["ade_m"] for g in report["grid"]}) == 3  # the parameter really changes predictions


def test_evaluation_reports_every_model_and_horizon():
    cfg = job_config(list(BASELINES), None)
    res = evaluate_models(cfg, build_models(cfg), _manoeuvring_data(50))
    assert set(res) == {"constant_velocity", "kalman"}
    counts = [m["count"] for m in res["kalman"]["overall"]]
    assert counts == [50, 50, 50]



def test_models_that_cannot_apply_are_reported_with_the_reason():
    cfg = job_config(["constant_velocity", "semantic_lstm", "junction_exit", "pedestrian"], None)
    data = _manoeuvring_data(20)
    hist = data.features["history"]
    rel, rel_h = to_obstacle_frame(hist["history_xy"], np.zeros((20, 20)), hist["history_xy"][:, -1],
                                   hist["heading"], hist["history_valid"])
    hist.update(history_rel_xy=rel, history_rel_heading=rel_h, history_speed=np.linalg.norm(rel, axis=-1) * 0)
    res = evaluate_models(cfg, build_models(cfg), data)
    assert "overall" in res["constant_velocity"]
    assert "no map" in res["semantic_lstm"]["skipped"]
    assert "'junction'" in res["junction_exit"]["skipped"]
    assert "'pedestrian' features, which these rows do not carry" in res["pedestrian"]["skipped"]
