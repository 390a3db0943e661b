"""A job as a Celery canvas: a chain of stage tasks, each routed to its queue."""

from __future__ import annotations

from celery import chain

from storage.settings import Settings
from workers.tasks import run_stage


def stage_queue(stage: str, settings: Settings) -> str:
    return settings.train_queue if stage == "train" else "cpu"


def enqueue_job(job_id: str, run: int, stages: list[str], settings: Settings) -> None:
    """Enqueue the given stages in order under run number `run`; call only after the job's rows are
    committed."""
    sigs = [
        run_stage.si(job_id, name, run, i == len(stages) - 1).set(queue=stage_queue(name, settings))
        for i, name in enumerate(stages)
    ]
    chain(*sigs).apply_async()


def enqueue_log_validation(log_id: str) -> None:
    from workers.tasks import validate_log

    validate_log.apply_async((log_id,), queue="cpu")
