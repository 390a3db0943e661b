"""class_metrics on hand-computed examples, and the two rule baselines on hand-made rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.errors import ConfigError
from core.evaluation.classification import PROB_FLOOR, class_metrics, labelled_rows
from core.models.base import ClassPrediction
from core.models.class_heuristics import nearest_exit_by_heading, smallest_offset_sequence

T, F = True, False


def test_counts_accuracy_nll_and_breakdown_by_number_of_candidates():
    probs = np.array([[0.7, 0.3, 0.0], [0.2, 0.5, 0.3], [0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.1, 0.0, 0.9]])
    mask = np.array([[T, T, F], [T, T, T], [F, F, F], [T, T, F], [T, F, T]])
    labels = np.array([0, 2, 1, -1, 0])  # row 2 has no candidate, row 3 a special label: neither counts
    np.testing.assert_array_equal(labelled_rows(labels, mask), [T, T, F, F, T])
    m = class_metrics(ClassPrediction(probs, mask), labels)
    assert m["count"] == 3
    assert m["top1_accuracy"] == pytest.approx(1 / 3)
    assert m["nll"] == pytest.approx(-(math.log(0.7) + math.log(0.3) + math.log(0.1)) / 3)
    assert m["chance_top1_accuracy"] == pytest.approx((1 / 2 + 1 / 3 + 1 / 2) / 3)
    assert set(m["by_candidates"]) == {"2", "3"}
    two = m["by_candidates"]["2"]
    assert two["count"] == 2 and two["top1_accuracy"] == 0.5
    assert two["nll"] == pytest.approx(-(math.log(0.7) + math.log(0.1)) / 2)
    assert m["by_candidates"]["3"] == {"count": 1, "top1_accuracy": 0.0, "nll": pytest.approx(-math.log(0.3)),
                                      "chance_top1_accuracy": pytest.approx(1 / 3)}


def test_ties_go_to_the_lowest_slot_and_zero_probability_is_clipped():
    probs = np.array([[0.5, 0.5], [1.0, 0.0]])
    mask = np.array([[T, T], [T, F]])
    m = class_metrics(ClassPrediction(probs, mask), np.array([1, 1]))
    assert m["top1_accuracy"] == 0.0
    assert m["nll"] == pytest.approx((-math.log(0.5) - math.log(PROB_FLOOR)) / 2)
    assert math.isfinite(m["nll"])


def test_nothing_to_count_gives_none_and_bad_shapes_are_refused():
    pred = ClassPrediction(np.zeros((2, 3)), np.zeros((2, 3), bool))
    m = class_metrics(pred, np.array([0, -5]))
    assert m == {"count": 0, "top1_accuracy": None, "nll": None, "chance_top1_accuracy": None, "by_candidates": {}}
    with pytest.raises(ConfigError):
        class_metrics(pred, np.array([0]))
    with pytest.raises(ConfigError, match="past the candidate slots"):
        class_metrics(ClassPrediction(np.ones((1, 3)) / 3, np.ones((1, 3), bool)), np.array([3]))


def _exits(headings: dict[int, float]) -> tuple[np.ndarray, np.ndarray]:
    points, mask = np.zeros((12, 4), np.float32), np.zeros(12, bool)
    for slot, h in headings.items():
        points[slot] = [10.0, 0.0, 10.0, h]
        mask[slot] = True
    return points, mask


def test_nearest_exit_by_heading_picks_the_smallest_wrapped_heading_difference():
    rows = [_exits({0: 0.3, 3: -0.1, 9: 1.5}), _exits({6: 2.0}), _exits({}),
            _exits({0: 3.1, 4: -3.0, 8: 2 * math.pi - 0.05})]  # the last one wraps to -0.05 rad
    features = {"exit_points": np.stack([r[0] for r in rows]), "exit_mask": np.stack([r[1] for r in rows])}
    features["exit_points"][0, 5, 3] = 0.0  # a masked slot with the best heading must not win
    pred = nearest_exit_by_heading(features, eps=0.1)
    np.testing.assert_allclose(pred.probabilities[0, [0, 3, 9]], [0.05, 0.9, 0.05])
    assert pred.probabilities[0, 5] == 0.0
    assert pred.probabilities[1, 6] == 1.0 and pred.probabilities[1].sum() == 1.0
    assert np.all(pred.probabilities[2] == 0.0)
    assert np.argmax(pred.probabilities[3]) == 8
    np.testing.assert_allclose(pred.probabilities[[0, 1, 3]].sum(1), 1.0)
    with pytest.raises(ConfigError, match="eps"):
        nearest_exit_by_heading(features, eps=0.0)


def test_smallest_offset_sequence_prefers_the_closest_lane_then_the_straighter_branch():
    k, p = 4, 5
    points = np.zeros((3, k, p, 4), np.float32)
    valid = np.zeros((3, k, p), bool)
    offset = np.zeros((3, k, 2), np.float32)
    mask = np.zeros((3, k), bool)
    mask[0, :3] = True  # three side-by-side lanes: the obstacle is 0.2 m right of the middle one
    offset[0, :3, 0] = [1.5, -0.2, 3.3]
    valid[0, :3] = True
    mask[1, :2] = True  # a fork: same first lane, branch 0 bends away by 0.8 rad on its last points
    offset[1, :2, 0] = 0.1
    valid[1, :2] = True
    points[1, 0, 2:, 2] = 0.8
    pred = smallest_offset_sequence({"lane_seq_points": points, "lane_seq_points_valid": valid,
                                     "lane_seq_offset": offset, "lane_seq_mask": mask})
    assert np.argmax(pred.probabilities[0]) == 1 and pred.probabilities[0, 3] == 0.0
    np.testing.assert_allclose(pred.probabilities[0, :3], [0.025, 0.95, 0.025])
    assert np.argmax(pred.probabilities[1]) == 1
    assert np.all(pred.probabilities[2] == 0.0)
    np.testing.assert_array_equal(pred.mask, mask)
