"""A job as a Celery canvas: a chain of stage tasks, each routed to its queue."""

from __future__ import annotations

from celery import chain, chord

from storage.settings import Settings
from workers.stages import PER_LOG_STAGES
from workers.tasks import finish_stage_parts, run_stage, run_stage_part


def stage_queue(stage: str, settings: Settings) -> str:
    return settings.train_queue if stage == "train" else "cpu"


def stage_signature(job_id: str, run: int, name: str, last: bool, log_ids: list[str], settings: Settings):  # noqa: ANN201
    queue = stage_queue(name, settings)
    if name in PER_LOG_STAGES:
        # One task per log, so more workers finish sooner; the chord body closes the stage.
        header = [run_stage_part.si(job_id, name, run, log_id).set(queue=queue) for log_id in log_ids]
        return chord(header, finish_stage_parts.s(job_id, name, run, last).set(queue=queue))
    return run_stage.si(job_id, name, run, last).set(queue=queue)


def enqueue_job(job_id: str, run: int, stages: list[str], log_ids: list[str], settings: Settings) -> None:
    """Enqueue the given stages in order under run number `run`; call only after the job's rows are
    committed."""
    sigs = [stage_signature(job_id, run, name, i == len(stages) - 1, log_ids, settings)
            for i, name in enumerate(stages)]
    chain(*sigs).apply_async()


def enqueue_log_validation(log_id: str) -> None:
    from workers.tasks import validate_log

    validate_log.apply_async((log_id,), queue="cpu")
