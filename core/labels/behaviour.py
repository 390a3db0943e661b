"""The behaviour label of each obstacle sample over the horizon (docs/annotation.md, "Behaviour").

In order of precedence: UNKNOWN without the whole horizon observed; STATIONARY when the obstacle never
gets farther than `stationary_max_displacement_m` from where it is; TURN_LEFT / TURN_RIGHT when its net
heading change reaches `turn_threshold_rad` (summed step by step, so a U-turn counts in full); a lane
change when its nearest lane at the horizon belongs to the routes of a same-direction neighbour of its
current lane (it crossed the boundary); STRAIGHT otherwise.

Displacement, not path length, decides "stationary": perception noise adds path length to a standing
car (3 cm of noise is about 1.6 m of path over 3 s at 10 Hz) but not displacement.
"""

from __future__ import annotations

import numpy as np

from core.labels.batch import TrackBatch
from core.labels.classes import Behaviour
from core.labels.config import LabelConfig
from core.labels.lane_geometry import wrap
from core.labels.lane_sequence import GROUP_LEFT, GROUP_RIGHT, SequenceLabels


def net_heading_change(future_heading: np.ndarray) -> np.ndarray:
    """(N,) heading change from t to t + horizon, rad, left positive, from per-step wrapped changes."""
    return np.sum(wrap(np.diff(future_heading, axis=1)), axis=1)


def label_behaviour(batch: TrackBatch, seq: SequenceLabels, config: LabelConfig) -> np.ndarray:
    xy = batch.future_xy
    displacement = np.max(np.hypot(xy[..., 0] - xy[:, :1, 0], xy[..., 1] - xy[:, :1, 1]), axis=1)
    dh = net_heading_change(batch.future_heading)
    out = np.full(len(batch), int(Behaviour.STRAIGHT), np.int8)
    out[seq.group_end == GROUP_RIGHT] = Behaviour.LANE_CHANGE_RIGHT
    out[seq.group_end == GROUP_LEFT] = Behaviour.LANE_CHANGE_LEFT
    out[dh <= -config.turn_threshold_rad] = Behaviour.TURN_RIGHT
    out[dh >= config.turn_threshold_rad] = Behaviour.TURN_LEFT
    out[displacement < config.stationary_max_displacement_m] = Behaviour.STATIONARY
    out[~batch.enough_future] = Behaviour.UNKNOWN
    return out
