"""SQLAlchemy 2 typed models: areas, maps, logs, jobs and their stages, bundles, API keys."""

from __future__ import annotations

import uuid
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import JSON, BigInteger, DateTime, Float, ForeignKey, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


def new_id() -> str:
    return uuid.uuid4().hex


def utcnow() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON, datetime: DateTime(timezone=True)}


class Area(Base):
    __tablename__ = "areas"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    name: Mapped[str] = mapped_column(String(64), unique=True, index=True)
    description: Mapped[str] = mapped_column(Text, default="")
    geofence: Mapped[list[Any]] = mapped_column(JSON)  # [[lon, lat], ...] WGS84 exterior ring
    origin_lat: Mapped[float] = mapped_column(Float)
    origin_lon: Mapped[float] = mapped_column(Float)
    topics: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    # This area's cap on a job's compute estimate; None: the service's (Settings.job_budget_hours).
    job_budget_hours: Mapped[float | None] = mapped_column(Float, default=None)
    # Logs older than this many days are deleted by the reaper (workers/log_deletion.py); None: kept.
    retention_days: Mapped[int | None] = mapped_column(Integer, default=None)
    # Set when an admin deletes the area (workers/area_deletion.py): from then on no caller sees it, and a
    # worker removes its rows and blobs, the area's row last. Re-set at each (re)queue of that worker task.
    deleting_since: Mapped[datetime | None] = mapped_column(default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class MapVersion(Base):
    __tablename__ = "map_versions"
    __table_args__ = (UniqueConstraint("area_id", "version"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    area_id: Mapped[str] = mapped_column(ForeignKey("areas.id"), index=True)
    version: Mapped[int] = mapped_column(Integer)
    # The format asked for at upload, or the one detected by validation; None until it is detected.
    source_format: Mapped[str | None] = mapped_column(String(32), default=None)
    sha256: Mapped[str] = mapped_column(String(64))
    # received → validating → valid | rejected (with the reason), as logs are: maps are parsed in a worker.
    status: Mapped[str] = mapped_column(String(16), default="received")
    reason: Mapped[str | None] = mapped_column(Text, default=None)
    source_key: Mapped[str | None] = mapped_column(String(512), default=None)  # the upload as it was sent
    # core.maps.import_options.MapImportOptions as given with the upload (None: the defaults).
    import_options: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    # The lane graph normalised to the JSON format; set once the version is valid.
    blob_key: Mapped[str | None] = mapped_column(String(512), default=None)
    summary: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class DriveLogRecord(Base):
    __tablename__ = "logs"
    __table_args__ = (UniqueConstraint("area_id", "sha256"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    area_id: Mapped[str] = mapped_column(ForeignKey("areas.id"), index=True)
    sha256: Mapped[str] = mapped_column(String(64))
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    filename: Mapped[str] = mapped_column(String(255), default="")
    blob_key: Mapped[str] = mapped_column(String(512))
    status: Mapped[str] = mapped_column(String(16), default="received", index=True)
    reason: Mapped[str | None] = mapped_column(Text, default=None)
    stats: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    road_test_id: Mapped[str] = mapped_column(String(255), default="")
    topics: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class UploadSession(Base):
    """A resumable upload (docs/api.md, "Resumable uploads"): the tus protocol through the API, or an S3
    multipart upload straight to the bucket. It becomes a log only once a worker has read the whole file
    back and found the size and sha256 that the client declared at creation."""

    __tablename__ = "upload_sessions"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    area_id: Mapped[str] = mapped_column(ForeignKey("areas.id"), index=True)
    protocol: Mapped[str] = mapped_column(String(16))  # tus | s3_multipart
    # open → assembling → completed (log_id set) | failed (reason); open ones expire (the reaper)
    state: Mapped[str] = mapped_column(String(16), default="open", index=True)
    reason: Mapped[str | None] = mapped_column(Text, default=None)
    filename: Mapped[str] = mapped_column(String(255), default="")
    topics: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    size_bytes: Mapped[int] = mapped_column(BigInteger)  # declared
    sha256: Mapped[str] = mapped_column(String(64), index=True)  # declared
    offset_bytes: Mapped[int] = mapped_column(BigInteger, default=0)  # tus: bytes stored so far
    part_count: Mapped[int] = mapped_column(Integer, default=0)  # tus: stored parts; s3: expected parts
    part_bytes: Mapped[int] = mapped_column(BigInteger, default=0)  # s3: the size of every part but the last
    s3_upload_id: Mapped[str | None] = mapped_column(String(1024), default=None)
    log_id: Mapped[str | None] = mapped_column(String(32), default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(default=utcnow)


class Job(Base):
    __tablename__ = "jobs"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    area_id: Mapped[str] = mapped_column(ForeignKey("areas.id"), index=True)
    state: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)  # logs split, stages, models, config
    reason: Mapped[str | None] = mapped_column(Text, default=None)
    # Each (re)start enqueues a new chain under a new run number; messages of an older chain that are
    # still in the broker see a different number and do nothing.
    run: Mapped[int] = mapped_column(Integer, default=1)
    bundle_id: Mapped[str | None] = mapped_column(String(32), default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    # When the current run was queued: at creation, then at each restart (the reaper's pickup clock).
    queued_at: Mapped[datetime | None] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(default=None)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)

    stages: Mapped[list[JobStage]] = relationship(
        back_populates="job", order_by="JobStage.position", cascade="all, delete-orphan"
    )


class JobStage(Base):
    __tablename__ = "job_stages"
    __table_args__ = (UniqueConstraint("job_id", "name"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id"), index=True)
    name: Mapped[str] = mapped_column(String(32))
    position: Mapped[int] = mapped_column(Integer)
    state: Mapped[str] = mapped_column(String(16), default="queued")
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    counters: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    output_key: Mapped[str | None] = mapped_column(String(512), default=None)
    reason: Mapped[str | None] = mapped_column(Text, default=None)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    started_at: Mapped[datetime | None] = mapped_column(default=None)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)
    heartbeat_at: Mapped[datetime | None] = mapped_column(default=None)

    job: Mapped[Job] = relationship(back_populates="stages")


class JobStagePart(Base):
    """One log's share of a stage that fans out per log (annotate, extract): a Celery chord's header
    task each. The stage finishes when every part has."""

    __tablename__ = "job_stage_parts"
    __table_args__ = (UniqueConstraint("job_id", "stage", "log_id"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id"), index=True)
    stage: Mapped[str] = mapped_column(String(32))
    log_id: Mapped[str] = mapped_column(String(32))
    state: Mapped[str] = mapped_column(String(16), default="queued")
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    samples: Mapped[int] = mapped_column(BigInteger, default=0)
    reused: Mapped[bool] = mapped_column(default=False)
    reason: Mapped[str | None] = mapped_column(Text, default=None)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)


class FeatureShard(Base):
    """The feature store's index: one row per stored table (sub-key × log × config hash)."""

    __tablename__ = "feature_shards"
    __table_args__ = (UniqueConstraint("subkey", "log_sha256", "config_hash"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    subkey: Mapped[str] = mapped_column(String(64), index=True)
    log_sha256: Mapped[str] = mapped_column(String(64))
    config_hash: Mapped[str] = mapped_column(String(64))
    road_test_id: Mapped[str] = mapped_column(String(255), index=True)
    blob_key: Mapped[str] = mapped_column(String(512))
    rows: Mapped[int] = mapped_column(BigInteger)
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    first_timestamp_ns: Mapped[int] = mapped_column(BigInteger)
    last_timestamp_ns: Mapped[int] = mapped_column(BigInteger)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Bundle(Base):
    __tablename__ = "bundles"
    __table_args__ = (UniqueConstraint("area_id", "version"), UniqueConstraint("job_id"))

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    area_id: Mapped[str] = mapped_column(ForeignKey("areas.id"), index=True)
    version: Mapped[int] = mapped_column(Integer)
    job_id: Mapped[str] = mapped_column(String(32))
    archive_key: Mapped[str] = mapped_column(String(512))
    report_key: Mapped[str] = mapped_column(String(512))
    sha256: Mapped[str] = mapped_column(String(64))
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    manifest: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class BundleChannelEvent(Base):
    """Append-only history of the release channels: every new bundle gets a `candidate` event; a
    promotion (automatic or by an admin) or a rollback gets a `stable` event naming the bundle that is
    stable from then on. The area's stable bundle is the one of its latest `stable` event."""

    __tablename__ = "bundle_channel_events"

    seq: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    area_id: Mapped[str] = mapped_column(ForeignKey("areas.id"), index=True)
    bundle_id: Mapped[str] = mapped_column(ForeignKey("bundles.id"))
    channel: Mapped[str] = mapped_column(String(16))  # candidate | stable
    # published | auto_promoted | kept_candidate | promoted | rolled_back
    action: Mapped[str] = mapped_column(String(32))
    reason: Mapped[str] = mapped_column(Text, default="")
    actor: Mapped[str] = mapped_column(String(64), default="system")  # "system" or the admin key's id
    at: Mapped[datetime] = mapped_column(default=utcnow)


class ApiKey(Base):
    __tablename__ = "api_keys"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    prefix: Mapped[str] = mapped_column(String(16), unique=True, index=True)
    key_hash: Mapped[str] = mapped_column(String(64))
    name: Mapped[str] = mapped_column(String(128), default="")
    role: Mapped[str] = mapped_column(String(16))  # admin | uploader | vehicle
    areas: Mapped[list[Any]] = mapped_column(JSON)  # area names, or ["*"]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(default=None)
