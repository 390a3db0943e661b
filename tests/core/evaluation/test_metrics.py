import numpy as np

from core.evaluation.metrics import EvaluationConfig, evaluate_predictions, horizon_metrics, select_windows


def test_ade_fde_by_hand():
    truth = np.zeros((2, 30, 2))
    pred = np.zeros((2, 30, 2))
    pred[0, :, 0] = 1.0  # constant 1 m error
    pred[1, :, 1] = np.linspace(0.1, 3.0, 30)  # error growing to 3 m
    valid = np.ones((2, 30), bool)
    m = horizon_metrics(pred, truth, valid, 3.0, 0.1)
    assert m.count == 2
    assert np.isclose(m.ade_m, (1.0 + np.linspace(0.1, 3.0, 30).mean()) / 2)
    assert np.isclose(m.fde_m, 2.0)
    m1 = horizon_metrics(pred, truth, valid, 1.0, 0.1)
    assert np.isclose(m1.fde_m, (1.0 + 1.0) / 2)


def test_windows_with_partial_future_do_not_count_at_that_horizon():
    truth = np.zeros((2, 80, 2))
    valid = np.ones((2, 80), bool)
    valid[1, 40:] = False
    res = evaluate_predictions(truth + 1.0, truth, valid, np.zeros(2, np.int8), np.zeros((2, 2)),
                               EvaluationConfig())
    counts = {m.horizon_s: m.count for m in res.overall}
    assert counts == {1.0: 2, 3.0: 2, 8.0: 1}


def test_select_windows_strides_per_track_and_needs_history():
    ids = np.array(["a"] * 25 + ["b"] * 12)
    ts = np.r_[np.arange(25), np.arange(12)] * 100_000_000
    hv = np.ones((37, 20), bool)
    hv[0, :-1] = False  # first sample of track a has only its current point
    rows = select_windows(ts, ids, hv, EvaluationConfig(stride_steps=10))
    assert rows.tolist() == [10, 20, 25, 35]
