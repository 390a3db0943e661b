"""All queries live here. Services and tasks call these; they never build SQL themselves."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import and_, delete, func, or_, select, update
from sqlalchemy.orm import Session

from core.errors import FleetcastError
from storage.models import (
    Area,
    Bundle,
    BundleChannelEvent,
    DriveLogRecord,
    FeatureShard,
    Job,
    JobStage,
    JobStagePart,
    MapVersion,
    UploadSession,
    utcnow,
)


# Areas
def area_by_name(session: Session, name: str) -> Area | None:
    return session.scalar(select(Area).where(Area.name == name))


def area_by_id(session: Session, area_id: str) -> Area | None:
    return session.get(Area, area_id)


def mark_area_deleting(session: Session, area_id: str, now: datetime) -> bool:
    """Takes the area out of every caller's scope; False when its deletion was requested already."""
    res = session.execute(update(Area).where(Area.id == area_id, Area.deleting_since.is_(None))
                          .values(deleting_since=now))
    return res.rowcount == 1


def areas_being_deleted(session: Session, cutoff: datetime) -> list[Area]:
    """Areas whose deletion was (re)queued before `cutoff` and that still exist: the task was lost."""
    return list(session.scalars(select(Area).where(Area.deleting_since.is_not(None), Area.deleting_since < cutoff)))


def jobs_blocking_area_deletion(session: Session, area_id: str) -> list[Job]:
    """Queued or running jobs that the area's deletion would pull data from under: its own, and those of
    other areas that train on its logs (a base area) or start from one of its bundles."""
    log_ids = set(session.scalars(select(DriveLogRecord.id).where(DriveLogRecord.area_id == area_id)))
    bundle_ids = set(session.scalars(select(Bundle.id).where(Bundle.area_id == area_id)))
    return [job for job in _active_jobs(session)
            if job.area_id == area_id or _logs_read(job) & log_ids
            or (job.spec or {}).get("warm_start_bundle_id") in bundle_ids
            or area_id in ((job.spec or {}).get("base_area_ids") or [])]


def _active_jobs(session: Session) -> list[Job]:
    return list(session.scalars(select(Job).where(Job.state.in_(("queued", "running")))))


def _logs_read(job: Job) -> set[str]:
    """The ids of the logs a job trains or evaluates on."""
    spec = job.spec or {}
    return set(spec.get("train_log_ids") or []) | set(spec.get("eval_log_ids") or [])


def shas_held_elsewhere(session: Session, area_id: str, column, shas: set[str],  # noqa: ANN001 - a sha256 column
                        batch: int = 500) -> set[str]:
    """Which of `shas` (of logs or maps: `column`) another area holds too: what they share is kept."""
    model, wanted = column.class_, sorted(shas)
    return {sha for i in range(0, len(wanted), batch)
            for sha in session.scalars(select(column).where(column.in_(wanted[i:i + batch]), model.area_id != area_id))}


def output_keys_outside(session: Session, area_id: str) -> set[str]:
    """The stage outputs (models, reports) of other areas' jobs: derived artifacts they share are kept."""
    q = (select(JobStage.output_key).join(Job, JobStage.job_id == Job.id)
         .where(Job.area_id != area_id, JobStage.output_key.is_not(None)))
    return set(session.scalars(q))


def delete_area_rows(session: Session, area_id: str) -> int:
    """Every row of the area, children first, and the area's own row last; the number of rows removed."""
    job_ids = select(Job.id).where(Job.area_id == area_id).scalar_subquery()
    removed = 0
    for stmt in (delete(BundleChannelEvent).where(BundleChannelEvent.area_id == area_id),
                 delete(Bundle).where(Bundle.area_id == area_id),
                 delete(JobStagePart).where(JobStagePart.job_id.in_(job_ids)),
                 delete(JobStage).where(JobStage.job_id.in_(job_ids)),
                 delete(Job).where(Job.area_id == area_id),
                 delete(UploadSession).where(UploadSession.area_id == area_id),
                 delete(DriveLogRecord).where(DriveLogRecord.area_id == area_id),
                 delete(MapVersion).where(MapVersion.area_id == area_id),
                 delete(Area).where(Area.id == area_id)):
        removed += session.execute(stmt).rowcount or 0
    return removed


# Maps
def latest_map(session: Session, area_id: str) -> MapVersion | None:
    """The newest valid version: the one jobs run on."""
    return session.scalar(select(MapVersion).where(MapVersion.area_id == area_id, MapVersion.status == "valid")
                          .order_by(MapVersion.version.desc()).limit(1))


def newest_map_version(session: Session, area_id: str) -> MapVersion | None:
    """The newest version whatever its status: received, validating, valid or rejected."""
    return session.scalar(
        select(MapVersion).where(MapVersion.area_id == area_id).order_by(MapVersion.version.desc()).limit(1)
    )


def map_by_id(session: Session, map_id: str) -> MapVersion | None:
    return session.get(MapVersion, map_id)


def claim_map_validation(session: Session, map_id: str) -> bool:
    """Move a map version to `validating` unless it is already decided; redelivered tasks may re-claim."""
    res = session.execute(update(MapVersion).where(MapVersion.id == map_id,
                                                   MapVersion.status.in_(("received", "validating")))
                          .values(status="validating"))
    return res.rowcount == 1


def map_versions(session: Session, area_id: str) -> list[MapVersion]:
    return list(session.scalars(select(MapVersion).where(MapVersion.area_id == area_id).order_by(MapVersion.version)))


def map_version(session: Session, area_id: str, version: int) -> MapVersion | None:
    return session.scalar(select(MapVersion).where(MapVersion.area_id == area_id, MapVersion.version == version))


def next_map_version(session: Session, area_id: str) -> int:
    current = session.scalar(select(func.max(MapVersion.version)).where(MapVersion.area_id == area_id))
    return (current or 0) + 1


# Logs
def log_by_sha(session: Session, area_id: str, sha256: str) -> DriveLogRecord | None:
    return session.scalar(
        select(DriveLogRecord).where(DriveLogRecord.area_id == area_id, DriveLogRecord.sha256 == sha256)
    )


def log_by_id(session: Session, log_id: str) -> DriveLogRecord | None:
    return session.get(DriveLogRecord, log_id)


def list_logs(session: Session, area_id: str, status: str | None = None, limit: int | None = None,
              after: str | None = None) -> list[DriveLogRecord]:
    """The area's logs, oldest first; with `limit`, at most that many after the log `after` (a page)."""
    q = select(DriveLogRecord).where(DriveLogRecord.area_id == area_id)
    if status:
        q = q.where(DriveLogRecord.status == status)
    q = _page(session, q, DriveLogRecord, after, area_id, descending=False)
    return list(session.scalars(q.limit(limit)))


def count_logs(session: Session, area_id: str, status: str | None = None) -> int:
    q = select(func.count()).select_from(DriveLogRecord).where(DriveLogRecord.area_id == area_id)
    if status:
        q = q.where(DriveLogRecord.status == status)
    return int(session.scalar(q) or 0)


def _page(session: Session, q, model, after: str | None, area_id: str, descending: bool):  # noqa: ANN001, ANN202
    """Keyset paging in (created_at, id) order: rows after the row `after`, which must be one of the
    area's (else PageCursorUnknown), so a page never skips or repeats a row while others are added."""
    order = (model.created_at.desc(), model.id.desc()) if descending else (model.created_at, model.id)
    q = q.order_by(*order)
    if after is None:
        return q
    mark = session.execute(select(model.created_at, model.id)
                           .where(model.id == after, model.area_id == area_id)).first()
    if mark is None:
        raise PageCursorUnknown(f"no row {after!r} to page after in this area", after=after)
    created, row_id = mark
    if descending:
        return q.where(or_(model.created_at < created, and_(model.created_at == created, model.id < row_id)))
    return q.where(or_(model.created_at > created, and_(model.created_at == created, model.id > row_id)))


class PageCursorUnknown(FleetcastError):
    """`after` names no row of the list being paged."""

    kind = "unknown_cursor"


def logs_by_ids(session: Session, ids: Sequence[str]) -> dict[str, DriveLogRecord]:
    rows = session.scalars(select(DriveLogRecord).where(DriveLogRecord.id.in_(list(ids))))
    return {r.id: r for r in rows}


def claim_log_validation(session: Session, log_id: str) -> bool:
    """Move a log to `validating` unless it is already decided; redelivered tasks may re-claim."""
    res = session.execute(
        update(DriveLogRecord)
        .where(DriveLogRecord.id == log_id, DriveLogRecord.status.in_(("received", "validating")))
        .values(status="validating")
    )
    return res.rowcount == 1


def logs_past_retention(session: Session, now: datetime, limit: int = 500) -> list[DriveLogRecord]:
    """Logs older than their area's retention, oldest first, at most `limit` a pass."""
    rows = session.execute(select(DriveLogRecord, Area.retention_days).join(Area, DriveLogRecord.area_id == Area.id)
                           .where(Area.retention_days.is_not(None)).order_by(DriveLogRecord.created_at)).all()
    out = []
    for row, days in rows:
        created = row.created_at if row.created_at.tzinfo else row.created_at.replace(tzinfo=now.tzinfo)
        if (now - created).total_seconds() > days * 86400:
            out.append(row)
            if len(out) >= limit:
                break
    return out


def jobs_using_log(session: Session, log_id: str) -> list[Job]:
    """Queued or running jobs (of any area: a base job reads other areas' logs) that train or evaluate on it."""
    return [j for j in _active_jobs(session) if log_id in _logs_read(j)]


def count_logs_with_sha(session: Session, sha256: str) -> int:
    """Logs of any area with this content: their feature tables are shared (keyed by content)."""
    return int(session.scalar(select(func.count()).select_from(DriveLogRecord)
                              .where(DriveLogRecord.sha256 == sha256)) or 0)


def feature_shards_of(session: Session, log_sha256: str) -> list[FeatureShard]:
    return list(session.scalars(select(FeatureShard).where(FeatureShard.log_sha256 == log_sha256)))


def delete_feature_shards(session: Session, shard_ids: Sequence[str], batch: int = 500) -> int:
    """Index rows by id, in batches (SQLite bounds the parameters of one statement)."""
    ids = list(shard_ids)
    return sum(session.execute(delete(FeatureShard).where(FeatureShard.id.in_(ids[i:i + batch]))).rowcount or 0
               for i in range(0, len(ids), batch))


def referenced_blob_keys(session: Session) -> set[str]:
    """Every blob key a row names: logs, map sources and lane graphs, feature tables (the sweeper's view)."""
    keys = set(session.scalars(select(DriveLogRecord.blob_key)))
    keys |= set(session.scalars(select(FeatureShard.blob_key)))
    for source, graph in session.execute(select(MapVersion.source_key, MapVersion.blob_key)):
        keys |= {k for k in (source, graph) if k}
    return keys


def unfinished_upload_ids(session: Session) -> set[str]:
    return set(session.scalars(select(UploadSession.id).where(UploadSession.state.in_(("open", "assembling")))))


def blob_is_referenced(session: Session, key: str) -> bool:
    """The same question for one key, asked again right before it is removed."""
    for column in (DriveLogRecord.blob_key, FeatureShard.blob_key, MapVersion.source_key, MapVersion.blob_key):
        if session.scalar(select(func.count()).where(column == key)):
            return True
    return False


# Resumable uploads
def upload_by_id(session: Session, upload_id: str) -> UploadSession | None:
    return session.get(UploadSession, upload_id)


def open_upload_by_sha(session: Session, area_id: str, sha256: str, protocol: str,
                       size_bytes: int) -> UploadSession | None:
    """An unfinished session for the same file: a second client, or a client that lost its state, resumes it."""
    return session.scalar(
        select(UploadSession).where(UploadSession.area_id == area_id, UploadSession.sha256 == sha256,
                                    UploadSession.protocol == protocol, UploadSession.size_bytes == size_bytes,
                                    UploadSession.state == "open", UploadSession.expires_at > utcnow())
        .order_by(UploadSession.created_at.desc()).limit(1))


def count_open_uploads(session: Session, area_id: str) -> int:
    return int(session.scalar(select(func.count()).select_from(UploadSession).where(
        UploadSession.area_id == area_id, UploadSession.state == "open", UploadSession.expires_at > utcnow())) or 0)


def advance_upload(session: Session, upload_id: str, from_offset: int, to_offset: int, expires_at: datetime) -> bool:
    """Record a stored part, only if no other request moved the offset meanwhile (tus PATCH)."""
    res = session.execute(
        update(UploadSession)
        .where(UploadSession.id == upload_id, UploadSession.state == "open",
               UploadSession.offset_bytes == from_offset)
        .values(offset_bytes=to_offset, part_count=UploadSession.part_count + 1, updated_at=utcnow(),
                expires_at=expires_at))
    return res.rowcount == 1


def claim_upload_assembly(session: Session, upload_id: str) -> bool:
    """open → assembling, once: the request that finishes the file hands it to a worker."""
    res = session.execute(update(UploadSession)
                          .where(UploadSession.id == upload_id, UploadSession.state == "open")
                          .values(state="assembling", updated_at=utcnow()))
    return res.rowcount == 1


def finish_upload(session: Session, upload_id: str, state: str, *, log_id: str | None = None,
                  reason: str | None = None) -> bool:
    res = session.execute(update(UploadSession)
                          .where(UploadSession.id == upload_id, UploadSession.state == "assembling")
                          .values(state=state, log_id=log_id, reason=reason, updated_at=utcnow()))
    return res.rowcount == 1


def expire_uploads(session: Session, now: datetime) -> list[UploadSession]:
    """Open sessions past their expiry become `failed`; returns them, for their parts to be removed."""
    rows = list(session.scalars(select(UploadSession).where(UploadSession.state == "open",
                                                            UploadSession.expires_at <= now)))
    for row in rows:
        row.state, row.reason, row.updated_at = "failed", "expired before it was finished", now
    return rows


def forget_finished_uploads(session: Session, cutoff: datetime) -> int:
    """Completed and failed sessions last changed before `cutoff` are deleted: their log (or their
    failure's reason) has been there for the client to read long enough, and they hold nothing stored."""
    res = session.execute(delete(UploadSession).where(UploadSession.state.in_(("completed", "failed")),
                                                      UploadSession.updated_at < cutoff))
    return res.rowcount or 0


def stale_assemblies(session: Session, cutoff: datetime) -> list[UploadSession]:
    """Sessions handed to a worker that has not finished them since `cutoff` (lost task, broker down)."""
    return list(session.scalars(select(UploadSession).where(UploadSession.state == "assembling",
                                                            UploadSession.updated_at < cutoff)))


# Jobs
def job_by_id(session: Session, job_id: str) -> Job | None:
    return session.get(Job, job_id)


def list_jobs(session: Session, area_id: str, limit: int | None = None, after: str | None = None) -> list[Job]:
    """The area's jobs, newest first; with `limit`, a page after the job `after`."""
    q = _page(session, select(Job).where(Job.area_id == area_id), Job, after, area_id, descending=True)
    return list(session.scalars(q.limit(limit)))


def stage(session: Session, job_id: str, name: str) -> JobStage | None:
    return session.scalar(select(JobStage).where(JobStage.job_id == job_id, JobStage.name == name))


def start_stage(session: Session, job_id: str, name: str) -> bool:
    """queued → running for a fanned-out stage; the first of its parts does this, the rest find it running."""
    now = utcnow()
    res = session.execute(
        update(JobStage)
        .where(JobStage.job_id == job_id, JobStage.name == name, JobStage.state == "queued")
        .values(state="running", attempts=JobStage.attempts + 1, started_at=now, heartbeat_at=now, reason=None)
    )
    return res.rowcount == 1


def claim_part(session: Session, job_id: str, stage: str, log_id: str, max_attempts: int) -> bool:
    res = session.execute(
        update(JobStagePart)
        .where(JobStagePart.job_id == job_id, JobStagePart.stage == stage, JobStagePart.log_id == log_id,
               JobStagePart.state.in_(("queued", "running")), JobStagePart.attempts < max_attempts)
        .values(state="running", attempts=JobStagePart.attempts + 1, reason=None)
    )
    return res.rowcount == 1


def part(session: Session, job_id: str, stage: str, log_id: str) -> JobStagePart | None:
    return session.scalar(select(JobStagePart).where(
        JobStagePart.job_id == job_id, JobStagePart.stage == stage, JobStagePart.log_id == log_id))


def finish_part(session: Session, job_id: str, stage: str, log_id: str, state: str, *, samples: int = 0,
                reused: bool = False, reason: str | None = None) -> None:
    session.execute(
        update(JobStagePart)
        .where(JobStagePart.job_id == job_id, JobStagePart.stage == stage, JobStagePart.log_id == log_id)
        .values(state=state, samples=samples, reused=reused, reason=reason, finished_at=utcnow())
    )


def parts_summary(session: Session, job_id: str, stage: str) -> dict[str, int]:
    """Counts of a fanned-out stage's parts: total, succeeded, reused, and the samples they produced."""
    rows = session.execute(
        select(JobStagePart.state, JobStagePart.reused, func.count(), func.coalesce(func.sum(JobStagePart.samples), 0))
        .where(JobStagePart.job_id == job_id, JobStagePart.stage == stage)
        .group_by(JobStagePart.state, JobStagePart.reused)
    ).all()
    out = {"total": 0, "succeeded": 0, "reused": 0, "samples": 0}
    for state, reused, count, samples in rows:
        out["total"] += count
        if state == "succeeded":
            out["succeeded"] += count
            out["samples"] += int(samples)
            out["reused"] += count if reused else 0
    return out


def reset_unfinished_parts(session: Session, job_id: str) -> None:
    session.execute(
        update(JobStagePart)
        .where(JobStagePart.job_id == job_id, JobStagePart.state != "succeeded")
        .values(state="queued", attempts=0, reason=None)
    )


def claim_stage(session: Session, job_id: str, name: str, max_attempts: int) -> bool:
    """Conditional update: only a queued stage, or one whose worker died mid-run (redelivered), can be
    claimed, and only while it has attempts left."""
    now = utcnow()
    res = session.execute(
        update(JobStage)
        .where(JobStage.job_id == job_id, JobStage.name == name, JobStage.state.in_(("queued", "running")),
               JobStage.attempts < max_attempts)
        .values(state="running", attempts=JobStage.attempts + 1, started_at=now, heartbeat_at=now, reason=None)
    )
    return res.rowcount == 1


def set_stage_progress(session: Session, job_id: str, name: str, progress: float, counters: dict[str, Any]) -> None:
    session.execute(
        update(JobStage)
        .where(JobStage.job_id == job_id, JobStage.name == name, JobStage.state == "running")
        .values(progress=max(0.0, min(1.0, progress)), counters=counters, heartbeat_at=utcnow())
    )


def finish_stage(session: Session, job_id: str, name: str, state: str, run: int, *, reason: str | None = None,
                 output_key: str | None = None, counters: dict[str, Any] | None = None) -> bool:
    """End a running stage of the job's current run; a cancelled stage or an older run stays as it is."""
    values: dict[str, Any] = {"state": state, "finished_at": utcnow(), "reason": reason}
    if state == "succeeded":
        values["progress"] = 1.0
    if output_key is not None:
        values["output_key"] = output_key
    if counters is not None:
        values["counters"] = counters
    current_run = select(Job.id).where(Job.id == job_id, Job.run == run).exists()
    res = session.execute(
        update(JobStage)
        .where(JobStage.job_id == job_id, JobStage.name == name, JobStage.state == "running", current_run)
        .values(**values)
    )
    return res.rowcount == 1


def set_job_state(session: Session, job_id: str, state: str, *, reason: str | None = None,
                  only_from: Sequence[str] | None = None, run: int | None = None, **extra: Any) -> bool:
    values: dict[str, Any] = {"state": state, "reason": reason, **extra}
    if state == "running":
        values.setdefault("started_at", utcnow())
    if state in ("succeeded", "failed", "cancelled"):
        values["finished_at"] = utcnow()
    q = update(Job).where(Job.id == job_id)
    if only_from is not None:
        q = q.where(Job.state.in_(list(only_from)))
    if run is not None:
        q = q.where(Job.run == run)
    return session.execute(q.values(**values)).rowcount == 1


def restart_job(session: Session, job_id: str, run: int) -> bool:
    """Atomically move a failed or cancelled job of run `run` to the next run; False if someone else did."""
    res = session.execute(
        update(Job)
        .where(Job.id == job_id, Job.run == run, Job.state.in_(("failed", "cancelled")))
        .values(run=Job.run + 1, state="queued", reason=None, finished_at=None, queued_at=utcnow())
    )
    return res.rowcount == 1


def set_job_bundle(session: Session, job_id: str, run: int, bundle_id: str) -> bool:
    """Attach the bundle only while the job's current run is still running (not cancelled meanwhile)."""
    res = session.execute(
        update(Job).where(Job.id == job_id, Job.run == run, Job.state == "running").values(bundle_id=bundle_id)
    )
    return res.rowcount == 1


def job_state(session: Session, job_id: str) -> str | None:
    return session.scalar(select(Job.state).where(Job.id == job_id))


# Bundles
def bundle_for_job(session: Session, job_id: str) -> Bundle | None:
    return session.scalar(select(Bundle).where(Bundle.job_id == job_id))


def bundle_by_id(session: Session, bundle_id: str) -> Bundle | None:
    return session.get(Bundle, bundle_id)


def bundle_by_sha256(session: Session, area_id: str, sha256: str) -> Bundle | None:
    return session.scalar(select(Bundle).where(Bundle.area_id == area_id, Bundle.sha256 == sha256).limit(1))


def list_bundles(session: Session, area_id: str, limit: int | None = None, after: str | None = None) -> list[Bundle]:
    """The area's bundles, newest first; with `limit`, a page after the bundle `after`."""
    q = _page(session, select(Bundle).where(Bundle.area_id == area_id), Bundle, after, area_id, descending=True)
    return list(session.scalars(q.limit(limit)))


def latest_bundle(session: Session, area_id: str) -> Bundle | None:
    return session.scalar(
        select(Bundle).where(Bundle.area_id == area_id).order_by(Bundle.version.desc()).limit(1)
    )


def next_bundle_version(session: Session, area_id: str) -> int:
    current = session.scalar(select(func.max(Bundle.version)).where(Bundle.area_id == area_id))
    return (current or 0) + 1


def touch_stage(session: Session, job_id: str, name: str) -> bool:
    """The heartbeat of a running stage, written by its worker while the stage body works."""
    res = session.execute(update(JobStage).where(JobStage.job_id == job_id, JobStage.name == name,
                                                 JobStage.state == "running").values(heartbeat_at=utcnow()))
    return res.rowcount == 1


def stale_stages(session: Session, cutoff: datetime) -> list[JobStage]:
    """Running stages whose heartbeat (or start, before the first beat) is older than `cutoff`."""
    last = func.coalesce(JobStage.heartbeat_at, JobStage.started_at)
    return list(session.scalars(select(JobStage).where(JobStage.state == "running", last < cutoff)))


def fail_stale_stage(session: Session, stage_id: str, cutoff: datetime, reason: str) -> bool:
    """Fail the stage and its job, but only if its heartbeat is still stale: a worker that beat since
    the query keeps its stage. Several reapers may race; one wins, the others change nothing."""
    last = func.coalesce(JobStage.heartbeat_at, JobStage.started_at)
    st = session.get(JobStage, stage_id)
    res = session.execute(update(JobStage).where(JobStage.id == stage_id, JobStage.state == "running", last < cutoff)
                          .values(state="failed", reason=reason, finished_at=utcnow()))
    if res.rowcount != 1:
        return False
    set_job_state(session, st.job_id, "failed", reason=f"stage {st.name} failed: {reason}",
                  only_from=("queued", "running"))
    return True


def _stalled(cutoff: datetime):  # noqa: ANN202 - a SQL condition on Job
    """No stage running, none finished since `cutoff`, and the run queued before it."""
    running = select(JobStage.id).where(JobStage.job_id == Job.id, JobStage.state == "running").exists()
    recent = select(JobStage.id).where(JobStage.job_id == Job.id, JobStage.finished_at >= cutoff).exists()
    queued = func.coalesce(Job.queued_at, Job.created_at)
    return Job.state.in_(("queued", "running")) & ~running & ~recent & (queued < cutoff)


def stalled_jobs(session: Session, cutoff: datetime) -> list[Job]:
    """Queued or running jobs with no running stage whose last event (being queued, or a stage
    finishing) is older than `cutoff`: nothing is working on them and nothing has for that long."""
    return list(session.scalars(select(Job).where(_stalled(cutoff))))


def fail_stalled_job(session: Session, job_id: str, cutoff: datetime, reason: str) -> bool:
    """Fail the job only if it is still stalled: a stage claimed since the query keeps it alive."""
    res = session.execute(update(Job).where(Job.id == job_id, _stalled(cutoff))
                          .values(state="failed", reason=reason, finished_at=utcnow()))
    return res.rowcount == 1


def fail_interrupted_jobs(session: Session, reason: str) -> int:
    """Fail every running stage and its job; returns how many jobs. Only for a start-up where no worker
    can be running yet (the embedded service owns its only worker)."""
    stages = list(session.scalars(select(JobStage).where(JobStage.state == "running")))
    for st in stages:
        st.state, st.reason, st.finished_at = "failed", reason, utcnow()
        set_job_state(session, st.job_id, "failed", reason=f"stage {st.name} failed: {reason}",
                      only_from=("queued", "running"))
    return len({st.job_id for st in stages})


def record_channel_event(session: Session, area_id: str, bundle_id: str, channel: str, action: str, reason: str,
                         actor: str = "system") -> BundleChannelEvent:
    event = BundleChannelEvent(area_id=area_id, bundle_id=bundle_id, channel=channel, action=action, reason=reason,
                               actor=actor)
    session.add(event)
    session.flush()
    return event


def stable_bundle(session: Session, area_id: str) -> Bundle | None:
    """The bundle of the area's latest `stable` event, or None before the first promotion."""
    event = session.scalar(select(BundleChannelEvent).where(
        BundleChannelEvent.area_id == area_id, BundleChannelEvent.channel == "stable")
        .order_by(BundleChannelEvent.seq.desc()).limit(1))
    return None if event is None else session.get(Bundle, event.bundle_id)


def channel_history(session: Session, area_id: str) -> list[BundleChannelEvent]:
    return list(session.scalars(select(BundleChannelEvent).where(BundleChannelEvent.area_id == area_id)
                                .order_by(BundleChannelEvent.seq)))


def promotion_of(session: Session, bundle_id: str) -> BundleChannelEvent | None:
    """The latest event about this bundle: why it is (or is not) stable."""
    return session.scalar(select(BundleChannelEvent).where(BundleChannelEvent.bundle_id == bundle_id)
                          .order_by(BundleChannelEvent.seq.desc()).limit(1))
