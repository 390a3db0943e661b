"""Request and response bodies of REST API v1 (the OpenAPI at /openapi.json is generated from these)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

NAME_PATTERN = r"^[a-z0-9][a-z0-9_-]{0,63}$"


class TopicsModel(BaseModel):
    """The four channel topics; they must differ (core.logs.validate.check_topics)."""

    obstacles: str = Field("/perception/obstacles", min_length=1, max_length=256)
    pose: str = Field("/localization/pose", min_length=1, max_length=256)
    plan: str = Field("/planning/trajectory", min_length=1, max_length=256)
    metadata: str = Field("/metadata", min_length=1, max_length=256)


class AreaBase(BaseModel):
    description: str = Field("", max_length=2000)
    geofence: list[tuple[float, float]] = Field(
        ..., min_length=3, max_length=10000,
        description="Geofence polygon, WGS84 [lon, lat] pairs (exterior ring; closing point optional)")
    origin_lat: float = Field(..., ge=-90, le=90, description="WGS84 latitude of the map frame's origin")
    origin_lon: float = Field(..., ge=-180, le=180, description="WGS84 longitude of the map frame's origin")
    topics: TopicsModel = Field(default_factory=TopicsModel, description="Default topics of this area's logs")
    job_budget_hours: float | None = Field(
        None, gt=0, le=100_000, description="Cap on a job's compute estimate in worker-hours; null: the service's "
                                            "(FLEETCAST_JOB_BUDGET_HOURS)")
    retention_days: int | None = Field(
        None, ge=1, le=36_500, description="Logs older than this many days are deleted, with what was derived from "
                                           "them; null: kept")

    @field_validator("geofence")
    @classmethod
    def _wgs84(cls, ring: list[tuple[float, float]]) -> list[tuple[float, float]]:
        for i, (lon, lat) in enumerate(ring):
            if not (-180 <= lon <= 180 and -90 <= lat <= 90):
                raise ValueError(f"point {i} ({lon}, {lat}) is not a WGS84 [lon, lat] pair")
        return ring


class AreaCreate(AreaBase):
    name: str = Field(..., pattern=NAME_PATTERN, description="Lowercase slug, unique")


class AreaUpdate(BaseModel):
    """Only the fields sent change; `job_budget_hours: null` returns the area to the service's budget, and
    `retention_days: null` keeps its logs for good."""
    model_config = ConfigDict(extra="forbid")
    description: str | None = Field(None, max_length=2000)
    job_budget_hours: float | None = Field(None, gt=0, le=100_000)
    retention_days: int | None = Field(None, ge=1, le=36_500)


class AreaPublic(AreaBase):
    model_config = ConfigDict(from_attributes=True)
    id: str
    name: str
    created_at: datetime


class AreaDeletion(BaseModel):
    """A deletion accepted: the area is out of every scope, and a worker is removing its data."""

    area: str
    id: str
    state: Literal["deleting"]


class MapVersionPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: str
    version: int
    status: Literal["received", "validating", "valid", "rejected"]
    reason: str | None
    source_format: str | None  # detected by validation when the upload did not name it
    sha256: str
    summary: dict[str, Any]  # counts, extent and the import report; empty until the version is valid
    import_options: dict[str, Any] | None = None  # as given with the upload (strict, projection, offsets)
    created_at: datetime


class LogPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: str
    sha256: str
    size_bytes: int
    filename: str
    status: Literal["received", "validating", "valid", "rejected"]
    reason: str | None
    stats: dict[str, Any]
    road_test_id: str
    topics: dict[str, Any]
    created_at: datetime


class UploadPublic(BaseModel):
    """A resumable upload: `offset_bytes` is what the service holds (tus); `log_id` is set once it is a log."""

    model_config = ConfigDict(from_attributes=True)
    id: str
    protocol: Literal["tus", "s3_multipart"]
    state: Literal["open", "assembling", "completed", "failed"]
    reason: str | None
    filename: str
    size_bytes: int
    sha256: str
    offset_bytes: int
    part_count: int
    part_bytes: int
    log_id: str | None
    created_at: datetime
    expires_at: datetime


class DirectUploadCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    size_bytes: int = Field(gt=0)
    sha256: str = Field(pattern="^[0-9a-fA-F]{64}$")
    filename: str = Field("", max_length=255)
    obstacles_topic: str | None = Field(None, max_length=255)
    pose_topic: str | None = Field(None, max_length=255)
    plan_topic: str | None = Field(None, max_length=255)
    metadata_topic: str | None = Field(None, max_length=255)


MAX_JOB_LOGS = 5000  # log ids of one job, training and held out each (docs/api.md)
LogId = Annotated[str, Field(max_length=64)]
Name = Annotated[str, Field(max_length=64)]


class JobCreate(BaseModel):
    log_ids: list[LogId] | None = Field(None, max_length=MAX_JOB_LOGS,
                                        description="Logs to use; default: all valid logs of the area")
    eval_log_ids: list[LogId] | None = Field(
        None, max_length=MAX_JOB_LOGS,
        description="Held-out logs for evaluation (the split is by log). Default: eval_fraction of them")
    eval_fraction: float = Field(0.25, gt=0, lt=1)
    stages: list[Name] | None = Field(
        None, max_length=16,
        description="A prefix of validate, annotate, extract, train, tune, evaluate, package; default all")
    models: list[Name] | None = Field(
        None, max_length=64,
        description="Model names; default every model (those that cannot apply to the area are skipped)")
    warm_start_bundle_id: str | None = Field(
        None, max_length=64,
        description="A bundle of another area: its learned models seed training here, and the report evaluates it "
                    "zero-shot on this area's held-out logs")
    base_areas: list[Name] | None = Field(
        None, max_length=8,
        description="Other areas (in the key's scope) whose valid logs join the training set, each read on "
                    "its own area's map: a base bundle, which other areas warm-start from. Evaluation stays "
                    "on this area's held-out logs")
    config: dict[str, Any] = Field(default_factory=dict, description="Overrides by section (see docs/api.md)")


class StagePublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    name: str
    state: str
    progress: float
    counters: dict[str, Any]
    reason: str | None
    attempts: int
    started_at: datetime | None
    finished_at: datetime | None
    duration_s: float | None = None


class JobPublic(BaseModel):
    id: str
    area: str
    state: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    reason: str | None
    # 1, then one more for each retry, by a user or by the reaper after a lost worker or message.
    run: int
    progress: float
    stages: list[StagePublic]
    train_log_ids: list[str]
    eval_log_ids: list[str]
    models: list[str]
    bundle_id: str | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    # The compute estimate it was accepted under: an upper bound, in hours of one worker on the reference
    # machine (docs/api.md, "Compute budget"); None for jobs from before estimates.
    estimate_hours: float | None = None


class BundlePublic(BaseModel):
    id: str
    area: str
    version: int
    job_id: str
    sha256: str
    size_bytes: int
    created_at: datetime
    archive_url: str
    report_url: str
    manifest: dict[str, Any]
    manifest_signature: dict[str, str] | None = Field(
        None, description="Ed25519 signature of the canonical manifest (the archive's manifest.sig)")
    latest: dict[str, Any] | None = Field(
        None, description="On /latest only: the signed, short-lived {area, version, sha256, expires} document")
    channel: str = Field("candidate", description="stable if it is the area's stable bundle, else candidate")
    promotion: dict[str, Any] | None = Field(None, description="The latest channel event about this bundle")


class ChannelEventPublic(BaseModel):
    seq: int
    bundle_id: str
    version: int
    channel: str
    action: str
    reason: str
    actor: str
    at: datetime


class PromoteRequest(BaseModel):
    reason: str = Field(..., min_length=1, max_length=2000, description="Why, for the channel history")


class RollbackRequest(BaseModel):
    bundle_id: str | None = Field(None, description="Default: the bundle that was stable before the current one")
    reason: str = Field(..., min_length=1, max_length=2000)


class SigningKeyPublic(BaseModel):
    key_id: str
    algorithm: str
    public_key_pem: str


class Health(BaseModel):
    status: str
    checks: dict[str, str] = Field(default_factory=dict)
