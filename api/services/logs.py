"""Registering a spooled upload as a log of an area, idempotent by sha256 within the area."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy.exc import IntegrityError

from api.services.queueing import enqueue_validation
from storage import artifact_keys
from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.db import session_scope
from storage.models import DriveLogRecord
from workers.pipeline import enqueue_log_validation


def register_log(area_id: str, spool: Path, sha: str, size: int, filename: str,
                 topics: dict[str, str]) -> tuple[DriveLogRecord, bool]:
    """Store the file and record the log; returns (log, created).

    Re-uploading a log that is already valid returns it unchanged. Re-uploading one that was rejected
    (perhaps under the wrong topics) or whose validation never ran (the broker was down) records the
    new topics and validates it again, so no log is ever stuck.
    """
    with session_scope() as s:
        existing = repo.log_by_sha(s, area_id, sha)
        if existing is not None:
            if existing.status != "valid":
                existing.status, existing.reason, existing.topics = "received", None, topics
                s.commit()
                _enqueue(existing.id)
            return existing, False
    key = artifact_keys.log_blob(area_id, sha)
    store = get_blob_store()
    if not store.exists(key):
        store.put_file(key, spool, consume=True)  # the spool file is ours to hand over
    try:
        with session_scope() as s:
            row = DriveLogRecord(area_id=area_id, sha256=sha, size_bytes=size, filename=filename, blob_key=key,
                                 status="received", topics=topics)
            s.add(row)
    except IntegrityError:
        # The same file finished uploading concurrently; both callers get that one log.
        with session_scope() as s:
            return repo.log_by_sha(s, area_id, sha), False
    _enqueue(row.id)  # only after the commit, so the worker finds the row
    return row, True


def _enqueue(log_id: str) -> None:
    enqueue_validation(enqueue_log_validation, "log", log_id)
