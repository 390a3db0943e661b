import math

import numpy as np

from core.evaluation.uncertainty import gaussian_metrics


def _case(scale: float):
    rng = np.random.default_rng(0)
    n, t = 4000, 30
    cov = np.array([[4.0, 1.2], [1.2, 1.0]])
    truth = rng.multivariate_normal([0, 0], cov, size=(n, t))
    pred = np.zeros((n, t, 2))
    return gaussian_metrics(pred, np.broadcast_to(cov * scale, (n, t, 2, 2)), truth, np.ones((n, t), bool), 3.0, 0.1)


def test_calibrated_gaussian_has_the_expected_coverage_and_nll():
    m = _case(1.0)
    assert m["count"] == 4000
    assert abs(m["inside_1sigma"] - (1 - math.exp(-0.5))) < 0.01
    assert abs(m["inside_2sigma"] - (1 - math.exp(-2))) < 0.01
    # Expected NLL of a 2-D Gaussian: 1 + log(2π) + ½ log det Σ.
    expected = 1 + math.log(2 * math.pi) + 0.5 * math.log(4.0 - 1.44)
    assert abs(m["nll"] - expected) < 0.02


def test_overconfident_covariances_cover_too_little_and_cost_nll():
    calibrated, tight = _case(1.0), _case(0.25)
    assert tight["inside_1sigma"] < 0.15 and tight["nll"] > calibrated["nll"] + 0.5


def test_windows_without_a_full_horizon_are_not_counted():
    valid = np.ones((3, 30), bool)
    valid[1, 29] = False
    m = gaussian_metrics(np.zeros((3, 30, 2)), np.broadcast_to(np.eye(2), (3, 30, 2, 2)), np.zeros((3, 30, 2)),
                         valid, 3.0, 0.1)
    assert m["count"] == 2
