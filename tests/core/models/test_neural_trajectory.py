"""The learned trajectory models through their public interface: they learn, export to ONNX with
parity, round-trip their weights, reproduce a seeded fit, and report calibrated-shaped uncertainty."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from core.errors import ConfigError
from core.evaluation.metrics import horizon_metrics
from core.models.constant_velocity import ConstantVelocityModel
from core.models.lstm.model import LSTMModel, SemanticLSTMModel, SemanticLSTMUncertaintyModel
from core.models.neural import onnx_export
from core.models.neural.training import BatchedDataset, fit, patience_from
from core.models.neural.training_config import TrainingConfig
from core.models.onnx_session import run_onnx
from tests.core.models.neural_data import arc_rows

FAST = {"epochs": 25, "hidden": 32, "embed": 16, "batch_size": 64, "learning_rate": 5e-3, "patience": 25}


def test_lstm_learns_turning_motion_better_than_constant_velocity():
    train, test = arc_rows(512, seed=1), arc_rows(128, seed=2)
    model = LSTMModel.from_overrides(FAST)
    report = model.fit(train)
    assert report["history"][-1]["train_loss"] < report["history"][0]["train_loss"]
    lstm = horizon_metrics(model.predict(test.features, 30).points, test.future_xy, test.future_valid, 3.0, 0.1)
    cv = horizon_metrics(ConstantVelocityModel().predict(test.features, 30).points, test.future_xy,
                         test.future_valid, 3.0, 0.1)
    assert lstm.count == cv.count == 128
    assert lstm.ade_m < 0.8 * cv.ade_m, (lstm.ade_m, cv.ade_m)


def test_seeded_fit_is_reproducible_on_cpu():
    data = arc_rows(128, seed=3)
    a, b = LSTMModel.from_overrides({**FAST, "epochs": 2}), LSTMModel.from_overrides({**FAST, "epochs": 2})
    a.fit(data)
    b.fit(data)
    for (ka, va), (kb, vb) in zip(a.net.state_dict().items(), b.net.state_dict().items(), strict=True):
        assert ka == kb and torch.equal(va, vb), ka


def test_validation_holds_out_whole_logs_and_reports_it():
    data = arc_rows(200, logs=5)
    model = LSTMModel.from_overrides({**FAST, "epochs": 1, "validation_fraction": 0.2})
    report = model.fit(data)
    assert report["validation_samples"] == 40 and report["samples"] == 160  # one log of five
    assert report["history"][0]["val_loss"] is not None


def _tiny_map_model(cls):
    return cls.from_overrides({**FAST, "epochs": 1, "raster_px": 64, "width_mult": 0.25, "map_dim": 8})


@pytest.mark.parametrize("cls", [LSTMModel, SemanticLSTMModel, SemanticLSTMUncertaintyModel])
def test_onnx_matches_torch(cls):
    model = cls.from_overrides(FAST) if cls is LSTMModel else _tiny_map_model(cls)
    example = onnx_export.trajectory_example(model, batch=3)
    with torch.no_grad():
        model.net.eval()
        expected = model.net(*example).numpy()
    names = ["history", "raster"][: len(example)]
    (got,) = run_onnx(model.artifacts()["model.onnx"], {n: t.numpy() for n, t in zip(names, example,
                                                                                                  strict=True)})
    assert got.shape == expected.shape == (3, 30, 5 if model.uncertainty else 2)
    np.testing.assert_allclose(got, expected, atol=1e-4, rtol=1e-4)


def test_artifacts_round_trip_gives_identical_predictions():
    data = arc_rows(64)
    model = LSTMModel.from_overrides({**FAST, "epochs": 1})
    model.fit(data)
    files = model.artifacts()
    again = LSTMModel(model.config, dict(model.params))
    again.load_artifacts(files)
    np.testing.assert_array_equal(model.predict(data.features, 30).points, again.predict(data.features, 30).points)
    with pytest.raises(ConfigError, match="state_dict.pt"):
        again.load_artifacts({"model.onnx": files["model.onnx"]})


def test_uncertainty_head_outputs_valid_gaussians():
    model = _tiny_map_model(SemanticLSTMUncertaintyModel)
    history, raster = onnx_export.trajectory_example(model, batch=4)
    out = model.net(history, raster).detach()
    assert (out[..., 2:4] > 0).all() and (out[..., 4].abs() < 1).all()


def test_map_model_refuses_rows_without_rasters():
    model = _tiny_map_model(SemanticLSTMModel)
    with pytest.raises(ConfigError, match="needs the area's map"):
        model.fit(arc_rows(32))


def test_warm_start_only_between_matching_architectures():
    a = LSTMModel.from_overrides(FAST)
    assert LSTMModel.from_overrides({**FAST, "epochs": 3}).warm_start_from(a)  # training fields may differ
    assert not LSTMModel.from_overrides({**FAST, "hidden": 64}).warm_start_from(a)
    assert not ConstantVelocityModel().warm_start_from(a)


class _MemoryCheckpoint:
    def __init__(self) -> None:
        self.data: bytes | None = None
        self.saves = 0

    def load(self) -> bytes | None:
        return self.data

    def save(self, data: bytes) -> None:
        self.data, self.saves = data, self.saves + 1


def assert_resumes_to_the_same_weights(cls, cfg: dict, data) -> None:  # noqa: ANN001
    """An interrupted fit, resumed from its checkpoint, ends with the uninterrupted fit's weights."""
    straight = cls.from_overrides(cfg)
    straight.fit(data)

    ckpt = _MemoryCheckpoint()
    crashing = cls.from_overrides(cfg)
    crashing.checkpoint = ckpt

    def crash(_fraction, counters):
        if counters.get("epoch") == 3 and "step" in counters:
            raise RuntimeError("worker lost")

    crashing.progress = crash
    with pytest.raises(RuntimeError, match="worker lost"):
        crashing.fit(data)
    assert ckpt.saves == 2  # epochs 1 and 2 finished

    resumed = cls.from_overrides(cfg)
    resumed.checkpoint = ckpt
    report = resumed.fit(data)
    assert [h["epoch"] for h in report["history"]] == [1, 2, 3] and ckpt.saves == 3
    for (k, a), (_, b) in zip(straight.net.state_dict().items(), resumed.net.state_dict().items(), strict=True):
        assert torch.equal(a, b), k


def test_interrupted_fit_resumes_from_its_checkpoint_to_the_same_weights():
    assert_resumes_to_the_same_weights(LSTMModel, {**FAST, "epochs": 3, "batch_size": 32}, arc_rows(96, seed=5))


class _Flat(BatchedDataset):
    def __len__(self) -> int:
        return 64

    def __getitems__(self, indices: list[int]) -> dict[str, torch.Tensor]:
        return {"x": torch.ones(len(indices), 1)}


def test_patience_waits_for_the_learning_rate_to_come_down():
    # A validation loss that never improves after epoch 1: patience 1 used to stop at epoch 2, at the
    # schedule's peak rate; stale epochs now count from half-way down the anneal.
    net = torch.nn.Linear(1, 1)

    def flat_loss(module, batch):  # noqa: ANN001, ANN202
        return module(batch["x"]).sum() * 0.0 + 1.0, len(batch["x"])

    groups = np.repeat(np.arange(4), 16)
    cfg = TrainingConfig(epochs=10, patience=1, batch_size=16, validation_fraction=0.25)
    result = fit(net, _Flat(), groups, flat_loss, cfg)
    assert patience_from(10) == 5.75
    assert result.stopped_early and len(result.history) == 6 and result.best_epoch == 1  # epoch 6 > 5.75
