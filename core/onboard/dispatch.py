"""Which model predicts which obstacle onboard: the bundle's declarative dispatch.

Each obstacle falls in one role by its type and, for vehicles, its priority (core/labels/priority.py,
run per frame against the ego's plan):

- `vehicle_caution`: near the ego's path or in its junction, at most 6 per frame. The paper runs the
  semantic map + LSTM here: the costliest model, on the few obstacles that matter most;
- `vehicle_normal`: every other vehicle: intentions (exit or lane-sequence model) and trajectory
  generation with the area's tuned cost weights;
- `vehicle_ignore`: behind the ego and moving away: a kinematic model is enough;
- `pedestrian`, `other` (bicycles, unknown).

A role lists models, first choice first; a bundle that lacks the first gets the next. The job's
`onboard` config section sets the lists, and the bundle's manifest carries them, so a vehicle runs what
the service chose (docs/onboard.md).

With `rank_by_report` (the default), packaging reorders the lists of the roles where accuracy decides
(RANKED_ROLES) by the job's own held-out measurement: the models its report scored on that role's
obstacles (by type, ADE at RANK_HORIZON_S of the most probable trajectory, at least RANK_MIN_WINDOWS
windows) come first, best first; the rest keep their listed order behind them. `vehicle_ignore` keeps
its list: those obstacles move away behind the ego, and the cheapest model is the point there. The
manifest records what was measured and chosen (`onboard.rule`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from core.errors import BundleError, ConfigError
from core.labels.classes import Priority
from core.logs.contract import TYPE_CODES
from core.models.registry import NUMPY_TRAJECTORY, ONNX_SCENE, ONNX_TRAJECTORY, families_run_as

# What the runtime can run as an obstacle's trajectory: the trajectory families of the registry, and
# generation from intentions (the exit and lane-sequence families are its priors, never run alone).
RUNNABLE = (*families_run_as(ONNX_TRAJECTORY), *families_run_as(ONNX_SCENE), *families_run_as(NUMPY_TRAJECTORY),
            "generation")
ROLES = ("vehicle_caution", "vehicle_normal", "vehicle_ignore", "pedestrian", "other")
_VEHICLE_ROLE = {int(Priority.CAUTION): "vehicle_caution", int(Priority.NORMAL): "vehicle_normal",
                 int(Priority.IGNORE): "vehicle_ignore"}


# The report's obstacle type each role's obstacles are (core.evaluation.metrics.TYPE_NAMES); "other"
# covers bicycles and unknown obstacles, scored together where both occur.
RANKED_ROLES = {"vehicle_caution": ("vehicle",), "vehicle_normal": ("vehicle",), "pedestrian": ("pedestrian",),
                "other": ("bicycle", "unknown")}
# Every role's obstacles as the report types them: what the promotion gate scores the dispatch on.
SCORED_ROLES = {**RANKED_ROLES, "vehicle_ignore": ("vehicle",)}
RANK_HORIZON_S = 3.0
RANK_MIN_WINDOWS = 30  # fewer held-out windows than this measure nothing: the listed order stands


@dataclass(frozen=True, slots=True)
class DispatchConfig:
    vehicle_caution: tuple[str, ...] = ("scene", "semantic_lstm_uncertainty", "semantic_lstm", "generation", "lstm",
                                        "kalman", "constant_velocity")
    vehicle_normal: tuple[str, ...] = ("scene", "generation", "lstm", "kalman", "constant_velocity")
    vehicle_ignore: tuple[str, ...] = ("constant_velocity", "kalman")
    pedestrian: tuple[str, ...] = ("pedestrian", "scene", "kalman", "constant_velocity")
    other: tuple[str, ...] = ("scene", "kalman", "constant_velocity")
    rank_by_report: bool = True  # packaging orders the RANKED_ROLES by the job's report

    def __post_init__(self) -> None:
        if not isinstance(self.rank_by_report, bool):
            raise ConfigError("onboard.rank_by_report must be true or false", section="onboard", key="rank_by_report")
        for role in ROLES:
            models = getattr(self, role)
            if isinstance(models, str) or not isinstance(models, tuple | list) or not models:
                raise ConfigError(f"onboard.{role} must be a non-empty list of model names", section="onboard",
                                  key=role)
            unknown = [m for m in models if m not in RUNNABLE]
            if unknown:
                raise ConfigError(f"onboard.{role} names models the runtime cannot run: {unknown}; "
                                  f"known: {list(RUNNABLE)}", section="onboard", key=role)
            if len(set(models)) != len(models):
                raise ConfigError(f"onboard.{role} lists a model twice", section="onboard", key=role)

    @classmethod
    def from_dict(cls, doc: Any) -> DispatchConfig:
        """The manifest's dispatch: role lists only, already in the order the vehicle uses."""
        if not isinstance(doc, dict) or set(doc) - set(ROLES):
            raise BundleError("the bundle's onboard dispatch must map roles to model lists",
                              roles=",".join(sorted(doc)) if isinstance(doc, dict) else type(doc).__name__)
        try:
            return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in doc.items()}, rank_by_report=False)
        except ConfigError as e:
            raise BundleError(f"the bundle's onboard dispatch is invalid: {e}") from None

    def as_dict(self) -> dict[str, list[str]]:
        """The role lists, as the manifest carries them."""
        return {role: list(getattr(self, role)) for role in ROLES}

    def ranked(self, metrics: dict[str, Any]) -> tuple[DispatchConfig, dict[str, Any]]:
        """The lists ordered by a report's `metrics` (the evaluate stage's, per model), and the record
        of what was measured: per ranked role, each listed model's ADE and window count, and the choice."""
        if not self.rank_by_report:
            return self, {"rank_by_report": False}
        lists, record = {}, {"rank_by_report": True, "horizon_s": RANK_HORIZON_S, "metric": "ade_m by type",
                             "min_windows": RANK_MIN_WINDOWS, "roles": {}}
        for role, types in RANKED_ROLES.items():
            listed = getattr(self, role)
            scores = {m: _role_ade(metrics.get(m), types) for m in listed}
            measured = sorted((m for m in listed if scores[m] is not None),
                              key=lambda m: (scores[m][0], listed.index(m)))
            lists[role] = (*measured, *(m for m in listed if m not in measured))
            record["roles"][role] = {"order": list(lists[role]),
                                     "measured": {m: {"ade_m": round(v[0], 4), "windows": v[1]}
                                                  for m, v in scores.items() if v is not None}}
        return dataclasses.replace(self, **lists, rank_by_report=False), record

    def resolve(self, available: set[str]) -> dict[str, str]:
        """Role → the first of its models the bundle has; a role left without one fails the load, before a
        vehicle drives with it."""
        out = {}
        for role in ROLES:
            found = [m for m in getattr(self, role) if m in available]
            if not found:
                raise BundleError(f"no model of the bundle serves onboard role {role!r}", role=role,
                                  wanted=",".join(getattr(self, role)), available=",".join(sorted(available)))
            out[role] = found[0]
        return out


def served(lists: dict[str, list[str]], metrics: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per role, the model a bundle with these role `lists` serves it with, and that model's 3 s ADE /
    FDE over the role's obstacle types in `metrics` (an evaluate stage's, per model). The served model is
    the first listed one that was evaluated (the bundle carries it), as the vehicle resolves it. The
    report has no per-priority rows, so the vehicle roles are scored on every vehicle window; a role
    with fewer than RANK_MIN_WINDOWS windows is left out (it measures nothing)."""
    out = {}
    for role, types in SCORED_ROLES.items():
        model = next((m for m in lists.get(role, []) if "by_type" in (metrics.get(m) or {})), None)
        scores = None if model is None else _role_scores(metrics[model], types)
        if scores is not None:
            out[role] = {"model": model, "ade_m": scores[0], "fde_m": scores[1], "windows": scores[2]}
    return out


def role_of(type_code: int, priority: int) -> str:
    if type_code == TYPE_CODES["vehicle"]:
        return _VEHICLE_ROLE[int(priority)]
    return "pedestrian" if type_code == TYPE_CODES["pedestrian"] else "other"


def _role_ade(result: dict | None, types: tuple[str, ...]) -> tuple[float, int] | None:
    """A model's ADE at RANK_HORIZON_S over the report's rows of `types`, window-weighted, or None
    where it was not measured on enough of them."""
    scores = _role_scores(result, types)
    return None if scores is None else (scores[0], scores[2])


def _role_scores(result: dict | None, types: tuple[str, ...]) -> tuple[float, float, int] | None:
    """(ADE, FDE, windows) at RANK_HORIZON_S over the rows of `types`, window-weighted, or None."""
    if not result or "by_type" not in result:
        return None
    ade, fde, count = 0.0, 0.0, 0
    for name in types:
        row = next((m for m in result["by_type"].get(name, []) if abs(m["horizon_s"] - RANK_HORIZON_S) < 1e-9), None)
        if row and row["count"] and row["ade_m"] is not None:
            ade += row["ade_m"] * row["count"]
            fde += (row.get("fde_m") if row.get("fde_m") is not None else math.nan) * row["count"]
            count += row["count"]
    return (ade / count, fde / count, count) if count >= RANK_MIN_WINDOWS else None
