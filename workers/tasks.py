"""Celery tasks. Thin: take ids, claim work with a conditional update, call the stage body, record
the outcome. Failures are recorded on the job with the stage's name and the reason."""

from __future__ import annotations

import logging
import time

from celery import Task, signals
from celery.exceptions import Ignore, SoftTimeLimitExceeded

from core.errors import ConfigError, FleetcastError, LogRejected
from core.logs.contract import Topics
from core.logs.reader import log_stats, read_log
from storage import artifact_keys
from storage import repositories as repo
from storage.blobs import StorageError, get_blob_store
from storage.db import session_scope
from storage.settings import get_settings
from workers import area_deletion, ingest
from workers.celery_app import celery_app
from workers.context import load_context
from workers.heartbeat import heartbeat
from workers.progress import JobCancelled
from workers.reaper import clean_temporaries
from workers.stage_registry import STAGES
from workers.stage_registry import stage as declared_stage

log = logging.getLogger("fleetcast.workers")

@signals.worker_ready.connect
def _remove_dead_temporaries(**_: object) -> None:
    # A worker killed mid-write on this host left its temporary files; they are named by their owner.
    clean_temporaries(get_settings())


@signals.worker_init.connect
def _load_stage_bodies(**_: object) -> None:
    # Once, in the worker's main process before its pool forks: the children share the loaded stage code
    # (and PyTorch) instead of each importing it on its first task.
    for declared in STAGES:
        declared.function()


@celery_app.task(name="fleetcast.validate_log", bind=True, acks_late=True, reject_on_worker_lost=True,
                 autoretry_for=(StorageError,), retry_backoff=2, retry_backoff_max=60, max_retries=4)
def validate_log(self: Task, log_id: str) -> None:
    """Decode a stored upload against the log contract; it becomes `valid` with stats or `rejected`.
    Storage errors are retried with backoff; past the cap the log is rejected with the reason, and a
    re-upload of the same file validates it again."""
    with session_scope() as s:
        if not repo.claim_log_validation(s, log_id):
            return  # already decided by an earlier delivery
        row = repo.log_by_id(s, log_id)
        blob_key, topics = row.blob_key, dict(row.topics or {})
        name = f"log {log_id}"  # reasons go to clients: the log's id, never the server's path
    try:
        with get_blob_store().local_copy(blob_key) as path:
            decoded = read_log(path, Topics(**topics), name=name)
    except (LogRejected, ConfigError) as e:
        _decide(log_id, "rejected", str(e))
        return
    except StorageError as e:
        if self.request.retries >= self.max_retries:
            _decide(log_id, "rejected", f"could not be validated, storage failed: {e}; upload it again to retry")
            return
        raise
    _decide(log_id, "valid", None, log_stats(decoded), decoded.metadata.road_test_id)


@celery_app.task(name="fleetcast.assemble_upload", acks_late=True, reject_on_worker_lost=True,
                 autoretry_for=(StorageError,), retry_backoff=2, retry_backoff_max=60, max_retries=6)
def assemble_upload(upload_id: str) -> str | None:
    """A finished resumable upload, read back and checked against its declared size and sha256, becomes a
    log (workers/ingest.py). Storage errors are retried; the reaper re-queues one left assembling."""
    return ingest.assemble_upload(upload_id)


@celery_app.task(name="fleetcast.delete_area", acks_late=True, reject_on_worker_lost=True,
                 autoretry_for=(StorageError,), retry_backoff=2, retry_backoff_max=60, max_retries=6)
def delete_area(area_id: str) -> int | None:
    """Remove an area whose deletion an admin accepted (workers/area_deletion.py); the reaper re-queues it
    while the area still exists."""
    purged = area_deletion.purge(area_id, get_settings())
    return None if purged is None else purged.blobs_removed


def _decide(log_id: str, status: str, reason: str | None, stats: dict | None = None,
            road_test_id: str = "") -> None:
    with session_scope() as s:
        row = repo.log_by_id(s, log_id)
        row.status, row.reason = status, reason
        if stats is not None:
            row.stats = stats
            row.road_test_id = road_test_id or row.id


def _fail(job_id: str, stage: str, run: int, state: str, reason: str) -> None:
    log.warning("stage %s: %s", state, reason)
    with session_scope() as s:
        repo.finish_stage(s, job_id, stage, state, run, reason=reason)
        if state == "failed":
            repo.set_job_state(s, job_id, "failed", reason=f"stage {stage} failed: {reason}",
                               only_from=("queued", "running"), run=run)


class StageTask(Task):
    def on_failure(self, exc, task_id, args, kwargs, einfo) -> None:  # noqa: ANN001 - Celery's signature
        # Reached only for what the task body could not record itself: the hard time limit.
        job_id, stage, run = args[:3]
        _fail(job_id, stage, run, "failed", f"stage stopped by the worker: {type(exc).__name__}: {exc}")


@celery_app.task(name="fleetcast.run_stage", base=StageTask, acks_late=True, reject_on_worker_lost=True)
def run_stage(job_id: str, stage: str, run: int, last: bool = False) -> None:
    """Run one pipeline stage of a job. A chain of these is the job; `Ignore` stops the chain."""
    max_attempts = get_settings().stage_max_attempts
    with session_scope() as s:
        job = repo.job_by_id(s, job_id)
        current = repo.stage(s, job_id, stage)
        if job is None or current is None or job.run != run or job.state in ("cancelled", "failed", "succeeded"):
            raise Ignore()
        if current.state == "succeeded":
            return  # redelivered after it finished: the chain goes on to the next stage
        if not repo.claim_stage(s, job_id, stage, max_attempts):
            gave_up = current.state in ("queued", "running") and current.attempts >= max_attempts
        else:
            gave_up = None
            repo.set_job_state(s, job_id, "running", only_from=("queued",), run=run)
    if gave_up:
        _fail(job_id, stage, run, "failed", f"gave up after {max_attempts} attempts: the worker running it "
                                            "was lost each time (killed, out of memory?)")
    if gave_up is not None:
        raise Ignore()
    started = time.monotonic()
    log.info("stage started", extra={"run": run})
    try:
        ctx = load_context(job_id, stage, run, get_blob_store())
        with heartbeat(job_id, stage, get_settings().stage_heartbeat_interval_s):
            output_key, counters = declared_stage(stage).function()(ctx)
    except JobCancelled:
        _fail(job_id, stage, run, "cancelled", "job was cancelled")
        raise Ignore() from None
    except SoftTimeLimitExceeded:
        _fail(job_id, stage, run, "failed", "stage exceeded its time limit")
        raise Ignore() from None
    except FleetcastError as e:
        _fail(job_id, stage, run, "failed", str(e))
        raise Ignore() from None
    except Exception as e:
        # Unexpected errors still end the job with a reason naming the stage; the traceback goes to the log.
        log.exception("stage %s of job %s crashed", stage, job_id)
        _fail(job_id, stage, run, "failed", f"internal error: {type(e).__name__}: {e}")
        raise Ignore() from None
    with session_scope() as s:
        counters = {**ctx.progress.counters, **counters}
        finished = repo.finish_stage(s, job_id, stage, "succeeded", run, output_key=output_key, counters=counters)
        if finished and last:
            repo.set_job_state(s, job_id, "succeeded", only_from=("running",), run=run)
    log.info("stage succeeded in %.1f s", time.monotonic() - started)
    if not finished:
        raise Ignore()  # cancelled or superseded meanwhile: the chain stops here


def _live(s, job_id: str, run: int):  # noqa: ANN001, ANN202 - session, Job | None
    job = repo.job_by_id(s, job_id)
    if job is None or job.run != run or job.state not in ("queued", "running"):
        return None
    return job


@celery_app.task(name="fleetcast.run_stage_part", acks_late=True, reject_on_worker_lost=True, ignore_result=False)
def run_stage_part(job_id: str, stage: str, run: int, log_id: str) -> str:
    """One log's share of a fanned-out stage (a chord header task). Returns "done", "skipped" or
    "failed" (its result feeds the chord, so it must never raise Ignore: the chord would wait forever)."""
    max_attempts = get_settings().stage_max_attempts
    with session_scope() as s:
        if _live(s, job_id, run) is None:
            return "skipped"
        current = repo.part(s, job_id, stage, log_id)
        if current is not None and current.state == "succeeded":
            return "done"  # redelivered after it finished
        repo.start_stage(s, job_id, stage)
        repo.set_job_state(s, job_id, "running", only_from=("queued",), run=run)
        claimed = repo.claim_part(s, job_id, stage, log_id, max_attempts)
    if not claimed:
        _fail(job_id, stage, run, "failed", f"log {log_id}: gave up after {max_attempts} attempts: the worker "
                                            "running it was lost each time (killed, out of memory?)")
        return "failed"
    try:
        ctx = load_context(job_id, stage, run, get_blob_store())
        with heartbeat(job_id, stage, get_settings().stage_heartbeat_interval_s):
            samples, reused = declared_stage(stage).function()(ctx, ctx.log(log_id))
    except JobCancelled:
        return "skipped"
    except SoftTimeLimitExceeded:
        return _part_failed(job_id, stage, run, log_id, "stage exceeded its time limit")
    except FleetcastError as e:
        return _part_failed(job_id, stage, run, log_id, str(e))
    except Exception as e:
        log.exception("part %s/%s of job %s crashed", stage, log_id, job_id)
        return _part_failed(job_id, stage, run, log_id, f"internal error: {type(e).__name__}: {e}")
    with session_scope() as s:
        repo.finish_part(s, job_id, stage, log_id, "succeeded", samples=samples, reused=reused)
        _record_parts_progress(s, job_id, stage)
    return "done"


def _part_failed(job_id: str, stage: str, run: int, log_id: str, reason: str) -> str:
    with session_scope() as s:
        repo.finish_part(s, job_id, stage, log_id, "failed", reason=reason)
    _fail(job_id, stage, run, "failed", f"log {log_id}: {reason}")
    return "failed"


def _parts_counters(s, job_id: str, stage: str) -> tuple[float, dict]:  # noqa: ANN001
    summary = repo.parts_summary(s, job_id, stage)
    counters = {"logs_done": summary["succeeded"], "logs_total": summary["total"],
                declared_stage(stage).counter: summary["samples"], "logs_reused": summary["reused"]}
    return summary["succeeded"] / max(1, summary["total"]), counters


def _record_parts_progress(s, job_id: str, stage: str) -> None:  # noqa: ANN001
    # Recomputed from the parts table by each part, so concurrent parts never lose each other's counts.
    fraction, counters = _parts_counters(s, job_id, stage)
    repo.set_stage_progress(s, job_id, stage, fraction, counters)


@celery_app.task(name="fleetcast.finish_stage_parts", acks_late=True, reject_on_worker_lost=True)
def finish_stage_parts(results: list[str], job_id: str, stage: str, run: int, last: bool = False) -> None:
    """The chord body: the stage succeeds once every part has; otherwise the chain stops here."""
    if any(r != "done" for r in results):
        raise Ignore()  # a part failed (recorded on the job) or the job was cancelled
    with session_scope() as s:
        if _live(s, job_id, run) is None:
            raise Ignore()
        _, counters = _parts_counters(s, job_id, stage)
        finished = repo.finish_stage(s, job_id, stage, "succeeded", run, counters=counters,
                                     output_key=f"{artifact_keys.FEATURES_PREFIX}/")
        if finished and last:
            repo.set_job_state(s, job_id, "succeeded", only_from=("running",), run=run)
    log.info("stage succeeded: all %d parts done", len(results))
    if not finished:
        raise Ignore()
