"""The intersection-exit MLP (the paper's junction model): a probability per exit sector for an obstacle
in or approaching a junction, over the up to 12 exits' features with their availability mask
(candidates.py holds the network and training shared with the lane-sequence model)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels.classes import N_SECTORS
from core.models.inputs import POSITION_SCALE_M
from core.models.neural.candidates import CandidateModel, CandidateModelConfig

EXIT_CHANNELS = ("forward", "left", "distance", "cos_heading_diff", "sin_heading_diff")


@dataclass(frozen=True)
class JunctionExitConfig(CandidateModelConfig):
    pass


def exit_inputs(junction: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(candidates (N, 12, 5) float32 as EXIT_CHANNELS, mask (N, 12) bool) from the `junction` sub-key.
    Positions in units of 10 m like the history; the heading difference as cos/sin so ±π is one angle."""
    p = junction["exit_points"].astype(np.float32)
    mask = junction["exit_mask"].astype(bool)
    h = p[..., 3]
    out = np.stack([p[..., 0] / POSITION_SCALE_M, p[..., 1] / POSITION_SCALE_M, p[..., 2] / POSITION_SCALE_M,
                    np.cos(h), np.sin(h)], axis=-1)
    return out * mask[..., None], mask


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
