"""Argoverse 2's multi-modal metrics: the best of the k most probable modes by endpoint error, its ADE
and FDE, the miss rate at 2 m and brier-minFDE; single-trajectory models count as one mode."""

from __future__ import annotations

import numpy as np
import pytest

from core.evaluation.metrics import EvaluationConfig, evaluate_predictions, horizon_metrics


def _straight(n_steps: int, end_y: float) -> np.ndarray:
    """A path from the origin to (n_steps, end_y), one metre of x per step, y linear."""
    t = np.arange(1, n_steps + 1)
    return np.stack([t.astype(float), end_y * t / n_steps], axis=-1)


def test_the_best_mode_is_chosen_by_endpoint_among_the_k_most_probable():
    steps = 10
    truth = _straight(steps, 0.0)[None]
    # Mode 0, the most probable: 1 m off at the end; mode 1: 3 m off; mode 2: exact. k = 1 sees mode 0
    # only; with K = 3, k = 6 takes all three.
    modes = np.stack([_straight(steps, 1.0), _straight(steps, 3.0), _straight(steps, 0.0)])[None]
    probs = np.array([[0.5, 0.3, 0.2]])
    m = horizon_metrics(modes[:, 0], truth, np.ones((1, steps), bool), 1.0, 0.1, modes, probs)
    assert m.modes == 3 and m.count == 1
    one, six = m.multimodal[1], m.multimodal[6]
    assert one["min_fde_m"] == pytest.approx(1.0) and m.fde_m == pytest.approx(1.0)
    assert one["min_ade_m"] == pytest.approx(np.mean(np.arange(1, 11) / 10))
    assert one["miss_rate"] == 0.0 and one["brier_min_fde_m"] == pytest.approx(1.0)  # p renormalised to 1
    assert six["min_fde_m"] == 0.0 and six["min_ade_m"] == 0.0
    # brier: the best mode's probability among the three, (1 - 0.2)².
    assert six["brier_min_fde_m"] == pytest.approx(0.64)
    assert m.as_dict()["min_fde6_m"] == 0.0 and m.as_dict()["miss_rate_1"] == 0.0


def test_misses_count_windows_whose_best_endpoint_is_beyond_two_metres():
    steps = 10
    truth = np.stack([_straight(steps, 0.0)] * 4)
    ends = [0.5, 1.9, 2.1, 5.0]
    pred = np.stack([_straight(steps, e) for e in ends])
    m = horizon_metrics(pred, truth, np.ones((4, steps), bool), 1.0, 0.1)
    # A single-trajectory model: one mode of probability 1, so k = 6 is k = 1.
    assert m.modes == 1 and m.multimodal[1] == m.multimodal[6]
    assert m.multimodal[1]["miss_rate"] == pytest.approx(0.5)
    assert m.multimodal[1]["min_fde_m"] == pytest.approx(np.mean(ends)) == pytest.approx(m.fde_m)


def test_every_cell_of_the_evaluation_carries_them():
    steps = 30
    truth = np.stack([_straight(steps, 0.0), _straight(steps, 4.0)])
    modes = np.stack([np.stack([_straight(steps, 4.0), _straight(steps, 0.0)])] * 2)
    probs = np.array([[0.6, 0.4], [0.6, 0.4]])
    ev = evaluate_predictions(modes[:, 0], truth, np.ones((2, steps), bool), np.array([0, 1]), np.zeros((2, 2)),
                              EvaluationConfig(horizons_s=(1.0, 3.0)), np.array([1, 2]), modes, probs)
    doc = ev.as_dict()
    at3 = doc["moving"][1]
    assert at3["modes"] == 2 and at3["min_fde6_m"] == 0.0 and at3["miss_rate_1"] == pytest.approx(0.5)
    assert doc["by_type"]["pedestrian"][1]["min_fde1_m"] == pytest.approx(0.0)
    assert doc["by_behaviour"]["straight"][1]["min_fde1_m"] == pytest.approx(4.0)
