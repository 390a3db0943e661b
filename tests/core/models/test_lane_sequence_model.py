"""The lane-sequence (cruise) model on synthetic candidates whose true sequence is the one the obstacle
is laterally closest to: input building, learning, ONNX parity, artifacts, seeded reproducibility."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from core.errors import ConfigError
from core.evaluation.classification import class_metrics
from core.labels.classes import Special
from core.models.base import OutputKind, TrainingData
from core.models.class_heuristics import smallest_offset_sequence
from core.models.intentions.lane_sequence import LaneSequenceModel, lane_sequence_inputs
from core.models.onnx_session import run_onnx
from tests.core.models.candidate_data import TINY, straight_history

K, P = 6, 10
def lane_data(n: int, seed: int, logs: int = 5, history_steps: int = 20, no_lane_share: float = 0.05) -> TrainingData:
    """Straight parallel candidates at random lateral offsets; points valid up to a random length."""
    rng = np.random.default_rng(seed)
    mask = np.arange(K)[None] < rng.integers(1, K + 1, n)[:, None]
    mask[rng.random(n) < no_lane_share] = False
    lateral = rng.uniform(-5.0, 5.0, (n, K))
    heading_diff = rng.normal(0.0, 0.05, (n, K))
    forward = np.broadcast_to(4.0 * np.arange(P), (n, K, P))
    points = np.stack([forward, np.broadcast_to(-lateral[..., None], (n, K, P)),
                       np.broadcast_to(-heading_diff[..., None], (n, K, P)), np.zeros((n, K, P))], -1)
    valid = (np.arange(P)[None, None] < rng.integers(3, P + 1, (n, K))[..., None]) & mask[..., None]
    features = {"lane_seq_points": (points * mask[..., None, None]).astype(np.float32),
                "lane_seq_points_valid": valid,
                "lane_seq_offset": (np.stack([lateral, heading_diff], -1) * mask[..., None]).astype(np.float32),
                "lane_seq_mask": mask}
    label = np.argmin(np.where(mask, np.abs(lateral), np.inf), axis=1).astype(np.int8)
    label[~mask.any(1)] = Special.NO_LANE
    return TrainingData({"history": straight_history(n, history_steps, rng, 15.0), "lane_sequence": features},
                        np.zeros((n, 30, 2)), np.ones((n, 30), bool), 0.1, log_index=np.arange(n) % logs,
                        labels={"lane_sequence_label": label})


@pytest.fixture(scope="module")
def trained() -> LaneSequenceModel:
    model = LaneSequenceModel.from_overrides({**TINY, "epochs": 12})
    model.fit(lane_data(1500, seed=1))
    return model


def test_inputs_scale_pad_and_zero_unused_slots():
    data = lane_data(20, seed=2, no_lane_share=0.3)
    seq = data.features["lane_sequence"]
    cand, mask = lane_sequence_inputs(seq, points=12)  # more points than the features hold: padded
    assert cand.shape == (20, K, 12 * 6 + 3) and cand.dtype == np.float32
    assert np.all(cand[~mask] == 0.0)
    per_point = cand[..., : 12 * 6].reshape(20, K, 12, 6)
    padded_valid = np.pad(seq["lane_seq_points_valid"], ((0, 0), (0, 0), (0, 2)))
    np.testing.assert_array_equal(per_point[..., 5] == 1.0, padded_valid)
    r, k = np.argwhere(mask)[0]
    np.testing.assert_allclose(cand[r, k, -3], seq["lane_seq_offset"][r, k, 0] / 2.0, rtol=1e-6)
    np.testing.assert_allclose(per_point[r, k, 1, 0], 0.4, rtol=1e-6)  # 4 m ahead in units of 10 m


def test_learns_the_laterally_closest_candidate(trained):
    assert trained.output is OutputKind.CLASS_PROBABILITIES
    test = lane_data(600, seed=7)
    labels = test.labels["lane_sequence_label"]
    pred = trained.predict_classes(test)
    some = pred.mask.any(1)
    np.testing.assert_allclose(pred.probabilities[some].sum(1), 1.0, atol=1e-12)
    assert np.all(pred.probabilities[~pred.mask] == 0.0) and np.all(pred.probabilities[~some] == 0.0)
    m = class_metrics(pred, labels)
    assert m["count"] == int((labels >= 0).sum())
    assert m["top1_accuracy"] > 0.85 > m["chance_top1_accuracy"] + 0.4, m
    # Without its heading term the offset heuristic is exact here by construction (the label rule).
    rule = smallest_offset_sequence(test.features["lane_sequence"], heading_weight_m_per_rad=0.0)
    assert class_metrics(rule, labels)["top1_accuracy"] == 1.0
    assert trained.params["candidate_slots"] == K
    assert trained.params["signature"]["inputs"][1]["shape"] == ["batch", K, P * 6 + 3]


def test_a_shorter_history_is_padded_to_the_configured_window(trained):
    short = lane_data(50, seed=3, history_steps=8)
    probs = trained.predict_classes(short).probabilities
    assert np.all(np.isfinite(probs))
    history, _, _ = trained.inputs(short.features)
    assert history.shape == (50, 20, 6) and np.all(history[:, :12] == 0.0) and np.all(history[:, 12:, 5] == 1.0)


def test_onnx_matches_torch(trained):
    data = lane_data(64, seed=4, no_lane_share=0.2)
    history, candidates, mask = trained.inputs(data.features)
    (onnx_probs,) = run_onnx(trained.artifacts()["model.onnx"],
                             {"history": history, "candidates": candidates, "mask": mask})
    with torch.no_grad():
        torch_probs = trained.net(*(torch.from_numpy(a) for a in (history, candidates, mask))).numpy()
    assert np.all(np.isfinite(onnx_probs))
    np.testing.assert_allclose(onnx_probs, torch_probs, atol=1e-4)


def test_artifacts_round_trip_gives_identical_predictions(trained):
    data = lane_data(100, seed=5)
    fresh = LaneSequenceModel.from_overrides(TINY)
    fresh.load_artifacts(trained.artifacts())
    np.testing.assert_array_equal(fresh.predict_classes(data).probabilities,
                                  trained.predict_classes(data).probabilities)


def test_seeded_cpu_fit_is_reproducible():
    data = lane_data(300, seed=6)
    states = []
    for _ in range(2):
        model = LaneSequenceModel.from_overrides({**TINY, "epochs": 2})
        model.fit(data)
        states.append(model.net.state_dict())
    for k in states[0]:
        assert torch.equal(states[0][k], states[1][k]), k


def test_predict_is_refused_and_lane_points_are_validated():
    with pytest.raises(ConfigError, match="classification"):
        LaneSequenceModel().predict({}, 30)
    with pytest.raises(ConfigError, match="lane_points"):
        LaneSequenceModel.from_overrides({"lane_points": 0})
    assert not LaneSequenceModel.from_overrides({"lane_points": 5}).warm_start_from(LaneSequenceModel())


@pytest.mark.slow
def test_on_ngsim_lankershim_the_model_matches_the_offset_rule(ngsim_dir, tmp_path):
    from tests.core.models.test_junction_exit_model import NGSIM_FIT, ngsim_split

    train, test = ngsim_split(ngsim_dir, tmp_path)
    model = LaneSequenceModel.from_overrides(NGSIM_FIT)
    model.fit(train)
    labels = test.labels["lane_sequence_label"]
    learned = class_metrics(model.predict_classes(test), labels)
    rule = class_metrics(smallest_offset_sequence(test.features["lane_sequence"]), labels)
    assert learned["count"] == rule["count"] > 2000
    # Measured: learned top-1 0.978, NLL 0.075; the rule 0.979, NLL 0.127 (eps 0.05); chance 0.36. On
    # NGSIM nearly every labelled sample keeps its lane, which the offset rule already gets right, so the
    # model is held to the rule's accuracy (within a point) and a better-calibrated NLL.
    assert learned["top1_accuracy"] > rule["top1_accuracy"] - 0.01
    assert learned["top1_accuracy"] > learned["chance_top1_accuracy"] + 0.5
    assert learned["nll"] < rule["nll"]
