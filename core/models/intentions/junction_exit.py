"""The intersection-exit MLP (the paper's junction model): a probability per exit sector for an obstacle
in or approaching a junction, over the up to 12 exits' features with their availability mask
(model.py holds the network and training shared with the lane-sequence model)."""

from __future__ import annotations

import numpy as np

from core.labels.classes import N_SECTORS
from core.models.intentions.config import JunctionExitConfig
from core.models.intentions.inputs import EXIT_CHANNELS, exit_inputs
from core.models.intentions.model import CandidateModel


class JunctionExitModel(CandidateModel):
    """Probability per exit sector for an obstacle in or approaching a junction (the paper's MLP)."""

    name = "junction_exit"
    consumes = ("history", "junction")
    Config = JunctionExitConfig
    label_column = "exit_label"
    default_slots = N_SECTORS
    input_builder = "exit_inputs"

    def candidate_channels(self) -> list[str]:
        return list(EXIT_CHANNELS)

    def candidate_inputs(self, features: dict[str, dict[str, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        return exit_inputs(features["junction"])
