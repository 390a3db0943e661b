"""A job's spec: what the API decided when it accepted the job, stored with the job row and read by every
stage. Typed and versioned, parsed once where it is read (JobSpec.from_dict)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from core.errors import ConfigError
from core.pipeline.config import JobConfig, config_from_dict

# Version 1: the first typed spec; rows written before it carry no version and read as 1.
SPEC_VERSION = 1


@dataclass(frozen=True, slots=True)
class JobSpec:
    train_log_ids: tuple[str, ...]
    eval_log_ids: tuple[str, ...]
    stages: tuple[str, ...]
    # The validated job config as stored (JobConfig.as_dict()). Kept as the document: a status read
    # needs only the model names, and building the JobConfig costs about a millisecond.
    config: dict[str, Any]
    map_version_id: str | None = None  # the area's map when the job was created; None without one
    warm_start_bundle_id: str | None = None
    version: int = SPEC_VERSION
    # A base job's training logs from other areas (docs/api.md, "Base bundles"): log id → the map
    # version of its own area when the job was created (None where that area had none). Those logs are
    # annotated and read on their own area's map; evaluation stays on this area's held-out logs.
    base_logs: dict[str, str | None] = field(default_factory=dict)
    base_area_ids: tuple[str, ...] = ()
    # The compute estimate the job was accepted under (core.pipeline.budget.Estimate.as_dict()).
    estimate: dict[str, Any] | None = None

    @property
    def log_ids(self) -> list[str]:
        return [*self.train_log_ids, *self.eval_log_ids]

    @property
    def models(self) -> list[str]:
        return list(self.config["models"])

    def job_config(self) -> JobConfig:
        return config_from_dict(self.config)

    def as_dict(self) -> dict[str, Any]:
        return {"version": self.version, "train_log_ids": list(self.train_log_ids),
                "eval_log_ids": list(self.eval_log_ids), "stages": list(self.stages), "config": self.config,
                "map_version_id": self.map_version_id, "warm_start_bundle_id": self.warm_start_bundle_id,
                "base_logs": dict(self.base_logs), "base_area_ids": list(self.base_area_ids),
                "estimate": self.estimate}

    def map_of(self, log_id: str) -> str | None:
        """The map version a log of the job is read on: its own area's."""
        return self.base_logs[log_id] if log_id in self.base_logs else self.map_version_id

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> JobSpec:
        version = doc.get("version", 1)
        if version != SPEC_VERSION:
            raise ConfigError(f"job spec version {version} is not one this service reads ({SPEC_VERSION})")
        try:
            return cls(tuple(doc["train_log_ids"]), tuple(doc["eval_log_ids"]), tuple(doc["stages"]),
                       dict(doc["config"]), doc.get("map_version_id"), doc.get("warm_start_bundle_id"), version,
                       dict(doc.get("base_logs") or {}), tuple(doc.get("base_area_ids") or ()),
                       doc.get("estimate"))
        except KeyError as e:
            raise ConfigError(f"job spec lacks {e.args[0]!r}") from None
