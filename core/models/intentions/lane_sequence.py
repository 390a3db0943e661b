"""The lane-sequence (cruise) model: a probability per candidate lane sequence of an obstacle on a lane,
as Apollo's cruise model gives one per lane sequence.

Each candidate is its centreline points ahead (docs/annotation.md, `lane_sequence` sub-key) and the
obstacle's offset from it, encoded by an MLP shared across candidates and scored together with the
obstacle's history encoding; a masked softmax over the K candidate slots (model.CandidateNet).
"""

from __future__ import annotations

import numpy as np

from core.labels.config import LabelConfig
from core.models.intentions.config import LaneSequenceConfig
from core.models.intentions.inputs import lane_sequence_channels, lane_sequence_inputs
from core.models.intentions.model import CandidateModel


class LaneSequenceModel(CandidateModel):
    name = "lane_sequence"
    consumes = ("history", "lane_sequence")
    Config = LaneSequenceConfig
    label_column = "lane_sequence_label"
    # K is the annotation's max_candidates; a fit records the data's K, which the export then uses.
    default_slots = LabelConfig().max_candidates
    input_builder = "lane_sequence_inputs"

    def candidate_channels(self) -> list[str]:
        return lane_sequence_channels(self.config.lane_points)

    def candidate_inputs(self, features: dict[str, dict[str, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        return lane_sequence_inputs(features["lane_sequence"], self.config.lane_points)
