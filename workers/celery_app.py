"""The Celery app. Policy lives here once: late acks with reject-on-worker-lost (every task is
idempotent), prefetch 1 for long tasks, named queues, soft limit below hard, and a broker visibility
timeout longer than the longest stage."""

from __future__ import annotations

import inspect

from celery import Celery, signals
from kombu import Queue

from storage.logging_setup import CONTEXT_FIELDS, configure_logging, set_context
from storage.settings import Settings, get_settings

QUEUES = ("cpu", "gpu")


def make_celery(settings: Settings) -> Celery:
    app = Celery("fleetcast", broker=settings.broker_url, backend=settings.result_backend,
                 include=["workers.tasks", "workers.map_validation", "workers.tracking"])
    app.conf.update(
        task_serializer="json",
        result_serializer="json",
        accept_content=["json"],
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_default_queue="cpu",
        task_queues=[Queue(q) for q in QUEUES],
        task_soft_time_limit=settings.stage_soft_time_limit_s,
        task_time_limit=settings.stage_hard_time_limit_s,
        broker_connection_retry_on_startup=True,
        worker_hijack_root_logger=False,
        task_ignore_result=True,  # results go to storage, never to the result backend
        worker_send_task_events=True,
        task_send_sent_event=True,
    )
    if settings.broker_url.startswith("sqla+"):
        # kombu's SQLAlchemy transport hands its options to create_engine(); it has no visibility
        # timeout (a fetched message is hidden until acked). A busy timeout rides out SQLite locks.
        app.conf.broker_transport_options = {"connect_args": {"timeout": 30}}
        app.conf.broker_pool_limit = 1
        # The transport polls its tables (1 s by default) and has no option for it that would not also
        # reach create_engine(); a chord-heavy job waits on several polls per stage, so poll faster.
        from kombu.transport import sqlalchemy as kombu_sqla

        kombu_sqla.Transport.polling_interval = 0.1
        app.conf.result_chord_retry_interval = 0.2
    else:
        app.conf.broker_transport_options = {"visibility_timeout": settings.broker_visibility_timeout_s}
        app.conf.result_backend_transport_options = {"visibility_timeout": settings.broker_visibility_timeout_s}
    return app


celery_app = make_celery(get_settings())


@signals.setup_logging.connect
def _configure_logging(loglevel: str | int | None = None, **_: object) -> None:
    # Connected, this replaces Celery's own logging set-up: the worker logs as the API does.
    configure_logging(get_settings().log_format, loglevel or "INFO")


@signals.task_prerun.connect
def _bind_log_context(task_id: str | None = None, task=None, args=None, kwargs=None, **_: object) -> None:  # noqa: ANN001
    """Every record a task logs carries its job, stage and log ids, taken from its own arguments."""
    try:
        bound = inspect.signature(task.run).bind_partial(*(args or ()), **(kwargs or {})).arguments
    except (TypeError, ValueError):
        bound = {}
    set_context(task_id=task_id, **{k: bound.get(k) for k in ("job_id", "stage", "log_id")})


@signals.task_postrun.connect
def _clear_log_context(**_: object) -> None:
    set_context(**dict.fromkeys(CONTEXT_FIELDS))


def declare_queues(app: Celery | None = None) -> None:
    """Create the queues before any worker or API process starts. kombu's SQLAlchemy transport creates
    a queue row on first use and two processes doing so at once crash one of them on the unique name."""
    app = app or celery_app
    with app.connection_for_write() as conn:
        channel = conn.default_channel
        for name in QUEUES:
            channel.queue_declare(queue=name, durable=True, auto_delete=False)
