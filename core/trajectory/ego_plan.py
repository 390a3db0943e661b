"""The ego's planned positions at an obstacle's future times, for the collision term: the latest plan
not newer than the frame and at most `max_age_s` old (the priority label's rule, docs/annotation.md),
read at t + k * step_s. NaN where no plan covers a time: the collision term then counts only the
covered samples."""

from __future__ import annotations

import numpy as np

from core.logs.contract import DriveLog


def plan_positions(log: DriveLog, timestamps_ns: np.ndarray, step_s: float, steps: int,
                   max_age_s: float = 1.0) -> np.ndarray | None:
    """(n, steps + 1, 2) planned ego positions for each timestamp, or None when the log has no plans."""
    if not log.plans:
        return None
    plans = sorted(log.plans, key=lambda p: p.timestamp_ns)
    plan_ts = np.array([p.timestamp_ns for p in plans], np.int64)
    stamps = np.asarray(timestamps_ns, np.int64)
    k = np.searchsorted(plan_ts, stamps, side="right") - 1
    out = np.full((len(stamps), steps + 1, 2), np.nan)
    offsets = np.arange(steps + 1) * step_s
    for i, (t, j) in enumerate(zip(stamps.tolist(), k.tolist(), strict=True)):
        if j < 0 or t - plan_ts[j] > max_age_s * 1e9 or len(plans[j].points) < 2:
            continue
        rel = np.array([p.relative_time_s for p in plans[j].points])
        xy = np.array([(p.x, p.y) for p in plans[j].points])
        q = (t - plan_ts[j]) / 1e9 + offsets
        inside = (q >= rel[0] - 1e-9) & (q <= rel[-1] + 1e-9)
        out[i, inside, 0] = np.interp(q[inside], rel, xy[:, 0])
        out[i, inside, 1] = np.interp(q[inside], rel, xy[:, 1])
    return out
