"""Process-wide logging for the API and the workers: one JSON object per line (python-json-logger),
each carrying the job, stage and log it concerns, so a log aggregator can follow one job across
every worker that touched it (docs/operations.md). FLEETCAST_LOG_FORMAT=text gives plain lines.

The ids live in context variables: a Celery task sets them from its arguments before it runs
(workers/celery_app.py), and every record logged meanwhile, by our code or a library, carries them.
"""

from __future__ import annotations

import contextvars
import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager

from pythonjsonlogger.json import JsonFormatter

CONTEXT_FIELDS = ("job_id", "stage", "log_id", "task_id")
_CONTEXT: dict[str, contextvars.ContextVar[str | None]] = {
    name: contextvars.ContextVar(f"fleetcast_{name}", default=None) for name in CONTEXT_FIELDS}
LOG_FORMATS = ("json", "text")


class ContextFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        for name, var in _CONTEXT.items():
            if getattr(record, name, None) is None:
                setattr(record, name, var.get())
        return True


def set_context(**values: str | None) -> list[contextvars.Token]:
    return [_CONTEXT[k].set(None if v is None else str(v)) for k, v in values.items() if k in _CONTEXT]


def reset_context(tokens: list[contextvars.Token]) -> None:
    for token in reversed(tokens):
        token.var.reset(token)


@contextmanager
def log_context(**values: str | None) -> Iterator[None]:
    tokens = set_context(**values)
    try:
        yield
    finally:
        reset_context(tokens)


def configure_logging(fmt: str = "json", level: str | int = "INFO") -> None:
    """Replace the root logger's handlers with one on stderr in the chosen format."""
    if fmt not in LOG_FORMATS:
        raise ValueError(f"log format must be one of {LOG_FORMATS}, not {fmt!r}")
    handler = logging.StreamHandler(sys.stderr)
    handler.addFilter(ContextFilter())
    if fmt == "json":
        handler.setFormatter(JsonFormatter(["levelname", "name", "message", "process", *CONTEXT_FIELDS],
                                           timestamp=True, rename_fields={"levelname": "level", "name": "logger"}))
    else:
        handler.setFormatter(logging.Formatter(
            "%(asctime)s %(levelname)s %(name)s [job=%(job_id)s stage=%(stage)s log=%(log_id)s] %(message)s"))
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level.upper() if isinstance(level, str) else level)
