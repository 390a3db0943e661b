"""A job as a Celery canvas: a chain of stage tasks, each routed to its queue. Tasks are named, not
imported, so that the API process that enqueues them never loads the stage code (and PyTorch)."""

from __future__ import annotations

from celery import chain, chord
from sqlalchemy.orm import Session

from core.errors import FleetcastError
from core.pipeline.spec import JobSpec
from storage import repositories as repo
from storage.models import Job
from storage.settings import Settings
from workers.celery_app import celery_app
from workers.stage_registry import stage


def stage_signature(job_id: str, run: int, name: str, last: bool, log_ids: list[str], settings: Settings):  # noqa: ANN201
    declared = stage(name)
    queue = declared.queue(settings)
    if declared.per_log:
        # One task per log, so more workers finish sooner; the chord body closes the stage.
        header = [celery_app.signature("fleetcast.run_stage_part", (job_id, name, run, log_id), immutable=True,
                                       queue=queue) for log_id in log_ids]
        return chord(header, celery_app.signature("fleetcast.finish_stage_parts", (job_id, name, run, last),
                                                  queue=queue))
    return celery_app.signature("fleetcast.run_stage", (job_id, name, run, last), immutable=True, queue=queue)


def enqueue_job(job_id: str, run: int, stages: list[str], log_ids: list[str], settings: Settings) -> None:
    """Enqueue the given stages in order under run number `run`; call only after the job's rows are
    committed."""
    sigs = [stage_signature(job_id, run, name, i == len(stages) - 1, log_ids, settings)
            for i, name in enumerate(stages)]
    chain(*sigs).apply_async()


def enqueue_log_validation(log_id: str) -> None:
    celery_app.send_task("fleetcast.validate_log", (log_id,), queue="cpu")


def enqueue_upload_assembly(upload_id: str) -> None:
    celery_app.send_task("fleetcast.assemble_upload", (upload_id,), queue="cpu")


def enqueue_area_deletion(area_id: str) -> None:
    celery_app.send_task("fleetcast.delete_area", (area_id,), queue="cpu")


def enqueue_map_validation(map_id: str) -> None:
    celery_app.send_task("fleetcast.validate_map", (map_id,), queue="cpu")


class RestartRefused(FleetcastError):
    """The job cannot be restarted: not failed or cancelled, nothing left to run, or restarted already."""

    kind = "restart_refused"


class BrokerUnavailable(FleetcastError):
    kind = "broker_unavailable"


def restart_job(session: Session, job: Job, settings: Settings) -> Job:
    """Move a failed or cancelled job to its next run and enqueue its unfinished stages (finished ones
    are kept; their outputs are reused). Messages of the old run still in the broker then do nothing.
    Shared by `POST /v1/jobs/{id}/retry` and the reaper."""
    if job.state not in ("failed", "cancelled"):
        raise RestartRefused(f"job is {job.state}; only failed or cancelled jobs can be retried", job=job.id)
    remaining = [st for st in job.stages if st.state != "succeeded"]
    if not remaining:
        raise RestartRefused("every stage of this job already succeeded; start a new job instead", job=job.id)
    if not repo.restart_job(session, job.id, job.run):
        raise RestartRefused("the job was restarted by another request", job=job.id)
    for st in remaining:
        st.state, st.reason, st.progress, st.finished_at = "queued", None, 0.0, None
    repo.reset_unfinished_parts(session, job.id)
    session.commit()
    session.refresh(job)
    enqueue_or_fail(session, job, [st.name for st in remaining], settings)
    return job


def enqueue_or_fail(session: Session, job: Job, stages: list[str], settings: Settings) -> None:
    """Enqueue the job's chain; if the broker refuses, the job says so instead of waiting forever."""
    try:
        enqueue_job(job.id, job.run, stages, JobSpec.from_dict(job.spec).log_ids, settings)
    except Exception as e:  # any broker failure
        repo.set_job_state(session, job.id, "failed", reason=f"could not be queued: broker unreachable "
                           f"({type(e).__name__}: {e}); retry the job", run=job.run)
        session.commit()
        raise BrokerUnavailable(f"job {job.id} was recorded but could not be queued ({type(e).__name__}); retry "
                                "it once the broker is back", job=job.id) from e
