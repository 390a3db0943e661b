"""Celery tasks. Thin: take ids, claim work with a conditional update, call the stage body, record
the outcome. Failures are recorded on the job with the stage's name and the reason."""

from __future__ import annotations

import logging

from celery.exceptions import Ignore, SoftTimeLimitExceeded

from core.errors import ConfigError, FleetcastError, LogRejected
from core.logs.contract import Topics
from core.logs.reader import log_stats, read_log
from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.db import session_scope
from workers.celery_app import celery_app
from workers.package import stage_package
from workers.progress import JobCancelled
from workers.stages import STAGE_FUNCTIONS, load_context

log = logging.getLogger("fleetcast.workers")

ALL_STAGE_FUNCTIONS = {**STAGE_FUNCTIONS, "package": stage_package}


@celery_app.task(name="fleetcast.validate_log", acks_late=True, reject_on_worker_lost=True)
def validate_log(log_id: str) -> None:
    """Decode a stored upload against the log contract; it becomes `valid` with stats or `rejected`."""
    with session_scope() as s:
        if not repo.claim_log_validation(s, log_id):
            return  # already decided by an earlier delivery
        row = repo.log_by_id(s, log_id)
        blob_key, topics = row.blob_key, dict(row.topics or {})
    blobs = get_blob_store()
    try:
        with blobs.local_copy(blob_key) as path:
            decoded = read_log(path, Topics(**topics))
        stats = log_stats(decoded)
        road_test_id = decoded.metadata.road_test_id
    except (LogRejected, ConfigError) as e:
        with session_scope() as s:
            row = repo.log_by_id(s, log_id)
            row.status, row.reason = "rejected", str(e)
        return
    with session_scope() as s:
        row = repo.log_by_id(s, log_id)
        row.status, row.reason, row.stats = "valid", None, stats
        row.road_test_id = road_test_id or row.id


def _fail(job_id: str, stage: str, state: str, reason: str) -> None:
    with session_scope() as s:
        repo.finish_stage(s, job_id, stage, state, reason=reason)
        if state == "failed":
            repo.set_job_state(s, job_id, "failed", reason=f"stage {stage} failed: {reason}",
                               only_from=("queued", "running"))


@celery_app.task(name="fleetcast.run_stage", acks_late=True, reject_on_worker_lost=True)
def run_stage(job_id: str, stage: str, run: int, last: bool = False) -> None:
    """Run one pipeline stage of a job. A chain of these is the job; `Ignore` stops the chain."""
    with session_scope() as s:
        job = repo.job_by_id(s, job_id)
        current = repo.stage(s, job_id, stage)
        if job is None or current is None or job.run != run or job.state in ("cancelled", "failed", "succeeded"):
            raise Ignore()
        if current.state == "succeeded":
            return  # redelivered after it finished: the chain goes on to the next stage
        if not repo.claim_stage(s, job_id, stage):
            raise Ignore()
        repo.set_job_state(s, job_id, "running", only_from=("queued",))
    try:
        ctx = load_context(job_id, stage, get_blob_store())
        output_key, counters = ALL_STAGE_FUNCTIONS[stage](ctx)
    except JobCancelled:
        _fail(job_id, stage, "cancelled", "job was cancelled")
        raise Ignore() from None
    except SoftTimeLimitExceeded:
        _fail(job_id, stage, "failed", "stage exceeded its time limit")
        raise Ignore() from None
    except FleetcastError as e:
        _fail(job_id, stage, "failed", str(e))
        raise Ignore() from None
    except Exception as e:
        # Unexpected errors still end the job with a reason naming the stage; the traceback goes to the log.
        log.exception("stage %s of job %s crashed", stage, job_id)
        _fail(job_id, stage, "failed", f"internal error: {type(e).__name__}: {e}")
        raise Ignore() from None
    with session_scope() as s:
        counters = {**ctx.progress.counters, **counters}
        repo.finish_stage(s, job_id, stage, "succeeded", output_key=output_key, counters=counters)
        if last:
            repo.set_job_state(s, job_id, "succeeded", only_from=("running",))
