"""Rule baselines for the two classification tasks, the bar the learned junction-exit and lane-sequence
models must clear (same ClassPrediction output, same metrics in core.evaluation.classification).

Both pick one candidate per row and give it probability 1 - eps; the other available candidates share
eps equally (a row with a single candidate gives it 1). A hard 0/1 choice would make the NLL infinite on
every miss; eps = 0.05 says "right about 95 % of the time", and is a parameter so a report can state the
eps its NLL was computed with. Ties go to the lowest slot (np.argmin), so results are deterministic.
"""

from __future__ import annotations

import numpy as np

from core.errors import ConfigError
from core.labels.lane_geometry import wrap
from core.models.base import ClassPrediction

DEFAULT_EPS = 0.05
# How many metres of lateral offset one radian of heading difference along the sequence ahead costs.
# Side-by-side candidates differ by a lane width (~3.5 m) in offset and little in heading, so the
# offset decides between lanes; candidates that share their first lane (a fork) have the same offset,
# and the heading term then prefers the one that bends least away from the obstacle's heading.
DEFAULT_HEADING_WEIGHT_M_PER_RAD = 1.0


def pick_with_eps(cost: np.ndarray, mask: np.ndarray, eps: float = DEFAULT_EPS) -> ClassPrediction:
    """The lowest-cost available slot per row gets 1 - eps, the other available ones share eps; rows
    without candidates are all zero."""
    if not 0.0 < eps < 1.0:
        raise ConfigError(f"baseline eps must be in (0, 1), not {eps}", key="eps")
    mask = mask.astype(bool)
    n_avail = mask.sum(axis=1)
    best = np.argmin(np.where(mask, cost, np.inf), axis=1)
    rest = np.where(n_avail > 1, eps / np.maximum(n_avail - 1, 1), 0.0)
    probs = np.where(mask, rest[:, None], 0.0)
    rows = np.flatnonzero(n_avail > 0)
    probs[rows, best[rows]] = np.where(n_avail[rows] > 1, 1.0 - eps, 1.0)
    return ClassPrediction(probs.astype(np.float64), mask)


def nearest_exit_by_heading(junction_features: dict[str, np.ndarray], eps: float = DEFAULT_EPS) -> ClassPrediction:
    """The exit whose heading is closest to the obstacle's (smallest |exit heading - obstacle heading|)
    from the `junction` sub-key (exit_points[..., 3], exit_mask)."""
    heading_diff = np.abs(wrap(junction_features["exit_points"][..., 3].astype(np.float64)))
    return pick_with_eps(heading_diff, junction_features["exit_mask"], eps)


def smallest_offset_sequence(lane_sequence_features: dict[str, np.ndarray], eps: float = DEFAULT_EPS,
                             heading_weight_m_per_rad: float = DEFAULT_HEADING_WEIGHT_M_PER_RAD) -> ClassPrediction:
    """The candidate with the smallest cost |lateral offset| + w · mean |heading difference| over its valid
    centreline points ahead (`lane_sequence` sub-key). A candidate with no valid point ahead uses the
    heading difference at the obstacle's projection (lane_seq_offset[..., 1])."""
    lateral = np.abs(lane_sequence_features["lane_seq_offset"][..., 0].astype(np.float64))
    at_obstacle = np.abs(wrap(lane_sequence_features["lane_seq_offset"][..., 1].astype(np.float64)))
    ahead = np.abs(wrap(lane_sequence_features["lane_seq_points"][..., 2].astype(np.float64)))
    valid = lane_sequence_features["lane_seq_points_valid"].astype(bool)
    count = valid.sum(axis=-1)
    mean_ahead = np.where(count > 0, (ahead * valid).sum(axis=-1) / np.maximum(count, 1), at_obstacle)
    return pick_with_eps(lateral + heading_weight_m_per_rad * mean_ahead, lane_sequence_features["lane_seq_mask"], eps)
