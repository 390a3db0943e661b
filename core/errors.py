"""Typed domain errors. Each says what failed and where, so a person can act on it."""

from __future__ import annotations

import math
from typing import Any


class FleetcastError(Exception):
    """Base of every domain error. `where` locates the failure (file, channel, index, field, element)."""

    kind = "error"

    def __init__(self, message: str, **where: Any) -> None:
        self.message = message
        self.where = {k: v for k, v in where.items() if v is not None}
        super().__init__(self.__str__())

    def __str__(self) -> str:
        if not self.where:
            return self.message
        loc = ", ".join(f"{k}={v}" for k, v in self.where.items())
        return f"{self.message} ({loc})"

    def to_dict(self) -> dict[str, Any]:
        # JSON has no NaN or infinity: a bad input's own value (width_m=inf) is shown as text.
        where = {k: repr(v) if isinstance(v, float) and not math.isfinite(v) else v for k, v in self.where.items()}
        return {"error": self.kind, "message": str(self), "where": where}


class LogRejected(FleetcastError):
    """A drive log violates the log contract (docs/log-format.md)."""

    kind = "log_rejected"


class MapImportError(FleetcastError):
    """An area map could not be imported; `where` names the offending element."""

    kind = "map_import_error"


class ConfigError(FleetcastError):
    """A job or model configuration is invalid."""

    kind = "config_error"


class ImportDataError(FleetcastError):
    """Public data (e.g. a CommonRoad scenario) could not be turned into logs."""

    kind = "import_error"


class BundleError(FleetcastError):
    """A model bundle is malformed or fails verification."""

    kind = "bundle_error"


class TuningError(FleetcastError):
    """The data cannot tune what was asked (nothing in it tells the truth from its candidates)."""

    kind = "tuning_error"
