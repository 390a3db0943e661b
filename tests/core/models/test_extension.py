"""The 3 s → 8 s extension: exact on straight lines and on circles (CTRV), constant velocity for
pedestrians, turn rates clipped on slow obstacles, covariances symmetric and growing."""

import numpy as np

from core.models.extension import MAX_LATERAL_ACCEL_MPS2, extend

DT = 0.1


def _circle(radius: float, speed: float, steps: int) -> np.ndarray:
    t = np.arange(1, steps + 1) * DT
    a = speed * t / radius
    return np.stack([radius * np.sin(a), radius * (1 - np.cos(a))], axis=-1)[None]


def test_a_straight_line_continues_at_its_speed():
    pts = np.stack([np.arange(1, 31) * 1.0, np.zeros(30)], axis=-1)[None]
    out, cov = extend(pts, None, DT, 80, np.array([True]))
    assert out.shape == (1, 80, 2) and np.allclose(out[0, -1], [80.0, 0.0], atol=1e-9)
    assert np.allclose(cov[0, :30], 0.0)


def test_a_vehicle_on_a_circle_stays_on_it_and_a_pedestrian_goes_straight():
    pts = _circle(50.0, 10.0, 30)  # 2 m/s² lateral: within the clip
    out, _ = extend(pts, None, DT, 80, np.array([True]))
    truth = _circle(50.0, 10.0, 80)
    assert np.abs(out - truth).max() < 0.05
    straight, _ = extend(pts, None, DT, 80, np.array([False]))
    v = (pts[0, -1] - pts[0, -2]) / DT
    assert np.allclose(straight[0, -1], pts[0, -1] + v * 5.0)


def test_a_slow_obstacles_turn_rate_is_clipped():
    pts = _circle(2.0, 2.0, 30)  # 2 m/s on a 2 m circle: 2 m/s² lateral, within the clip
    tight = _circle(0.5, 2.0, 30)  # 8 m/s² lateral: clipped to 4
    out, _ = extend(tight, None, DT, 80, np.array([True]))
    d = np.diff(out[0, 29:], axis=0)
    h = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    rate = np.abs(np.diff(h)).max() / DT
    assert rate <= 1.01 * MAX_LATERAL_ACCEL_MPS2 / 2.0
    assert np.isfinite(extend(pts, None, DT, 80, np.array([True]))[0]).all()


def test_covariances_start_from_the_models_and_grow():
    pts = np.stack([np.arange(1, 31) * 1.0, np.zeros(30)], axis=-1)[None]
    start = np.tile(np.eye(2) * 0.3, (1, 30, 1, 1))
    _, cov = extend(pts, start, DT, 80, np.array([True]))
    assert np.allclose(cov[0, :30], start[0])
    assert np.allclose(cov, np.swapaxes(cov, -1, -2))
    tr = np.trace(cov[0], axis1=-2, axis2=-1)
    assert (np.diff(tr[29:]) > 0).all() and np.linalg.eigvalsh(cov[0, 79]).min() > 0.3
