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
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from core.errors import BundleError, ConfigError
from core.labels.classes import Priority
from core.logs.contract import TYPE_CODES
from core.models.registry import NUMPY_TRAJECTORY, ONNX_TRAJECTORY, families_run_as

# What the runtime can run as an obstacle's trajectory: the trajectory families of the registry, and
# generation from intentions (the exit and lane-sequence families are its priors, never run alone).
RUNNABLE = (*families_run_as(ONNX_TRAJECTORY), *families_run_as(NUMPY_TRAJECTORY), "generation")
ROLES = ("vehicle_caution", "vehicle_normal", "vehicle_ignore", "pedestrian", "other")
_VEHICLE_ROLE = {int(Priority.CAUTION): "vehicle_caution", int(Priority.NORMAL): "vehicle_normal",
                 int(Priority.IGNORE): "vehicle_ignore"}


@dataclass(frozen=True, slots=True)
class DispatchConfig:
    vehicle_caution: tuple[str, ...] = ("semantic_lstm_uncertainty", "semantic_lstm", "generation", "lstm",
                                        "kalman", "constant_velocity")
    vehicle_normal: tuple[str, ...] = ("generation", "lstm", "kalman", "constant_velocity")
    vehicle_ignore: tuple[str, ...] = ("constant_velocity", "kalman")
    pedestrian: tuple[str, ...] = ("pedestrian", "kalman", "constant_velocity")
    other: tuple[str, ...] = ("kalman", "constant_velocity")

    def __post_init__(self) -> None:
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
        if not isinstance(doc, dict) or set(doc) - set(ROLES):
            raise BundleError("the bundle's onboard dispatch must map roles to model lists",
                              roles=",".join(sorted(doc)) if isinstance(doc, dict) else type(doc).__name__)
        try:
            return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in doc.items()})
        except ConfigError as e:
            raise BundleError(f"the bundle's onboard dispatch is invalid: {e}") from None

    def as_dict(self) -> dict[str, list[str]]:
        return {k: list(v) for k, v in dataclasses.asdict(self).items()}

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


def role_of(type_code: int, priority: int) -> str:
    if type_code == TYPE_CODES["vehicle"]:
        return _VEHICLE_ROLE[int(priority)]
    return "pedestrian" if type_code == TYPE_CODES["pedestrian"] else "other"
