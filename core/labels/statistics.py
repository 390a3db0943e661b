"""label_statistics: label distributions of one or more label tables, for the job report."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from core.features.table import FeatureTable
from core.labels.classes import N_SECTORS, Behaviour, Priority, Scenario, Special
from core.logs.contract import TYPE_CODES

_MOVING_MPS = 1.0  # "moving" for the lane-assignment share: faster than walking pace


def _counts(values: np.ndarray, names: dict[int, str]) -> dict[str, int]:
    return {name: int(np.count_nonzero(values == code)) for code, name in names.items()}


def _share(mask: np.ndarray, of: np.ndarray) -> float | None:
    total = int(np.count_nonzero(of))
    return None if total == 0 else float(np.count_nonzero(mask & of)) / total


def label_statistics(tables: Iterable[FeatureTable]) -> dict:
    """Counts per behaviour, exit sector (and special value), priority, scenario and lane-sequence
    outcome, and the share of samples with a valid lane assignment (all, vehicles, moving vehicles).
    A share is None where there is nothing to divide by."""
    tables = list(tables)
    col = {
        name: np.concatenate([t.columns[name] for t in tables]) if tables else np.zeros(0)
        for name in ("behaviour", "exit_label", "priority", "scenario", "lane_sequence_label", "lane_valid",
                     "type", "speed_mps", "priority_has_ego")
    }
    specials = {int(s): s.name.lower() for s in Special}
    exit_specials = (Special.NOT_ENOUGH_FUTURE, Special.AMBIGUOUS, Special.NOT_APPLICABLE)
    exit_names = {k: str(k) for k in range(N_SECTORS)} | {int(s): specials[int(s)] for s in exit_specials}
    seq = col["lane_sequence_label"]
    vehicle = col["type"] == TYPE_CODES["vehicle"]
    moving_vehicle = vehicle & (col["speed_mps"] > _MOVING_MPS)
    valid = col["lane_valid"].astype(bool)
    return {
        "samples": int(len(seq)),
        "behaviour": _counts(col["behaviour"], {int(b): b.name.lower() for b in Behaviour}),
        "exit_sector": _counts(col["exit_label"], exit_names),
        "priority": _counts(col["priority"], {int(p): p.name.lower() for p in Priority}),
        "priority_without_ego": int(np.count_nonzero(~col["priority_has_ego"].astype(bool))),
        "scenario": _counts(col["scenario"], {int(s): s.name.lower() for s in Scenario}),
        "lane_sequence": {"labelled": int(np.count_nonzero(seq >= 0))}
        | _counts(seq, {k: v for k, v in specials.items() if k != Special.NOT_APPLICABLE}),
        "lane_valid_share": _share(valid, np.ones(len(valid), bool)),
        "lane_valid_share_vehicles": _share(valid, vehicle),
        "lane_valid_share_moving_vehicles": _share(valid, moving_vehicle),
    }
