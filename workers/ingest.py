"""A log's arrival, whichever way its bytes came: one request through the API, tus parts through the
API, or an S3 multipart upload straight to the bucket. The blob is stored by content first, then its
row is recorded (idempotent by sha256 within the area), then its validation is queued.

A resumable upload becomes a log here, in a worker: the whole file is read back and its size and sha256
must be the ones the client declared, so that no API process ever streams a multi-gigabyte object."""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Callable, Iterable
from pathlib import Path

from sqlalchemy.exc import IntegrityError

from core.errors import FleetcastError
from storage import artifact_keys
from storage import repositories as repo
from storage.blobs import BlobStore, StorageError, get_blob_store
from storage.db import session_scope
from storage.models import DriveLogRecord
from storage.settings import get_settings
from storage.temp_files import owned_tempfile, upload_spool_dir
from workers.pipeline import enqueue_log_validation

log = logging.getLogger("fleetcast.workers.ingest")
READ_BYTES = 8 * 1024 * 1024


class UploadMismatch(FleetcastError):
    """The bytes received are not the file the client declared (size or sha256)."""

    kind = "upload_mismatch"


def record_log(area_id: str, blob_key: str, sha: str, size: int, filename: str, topics: dict[str, str],
               enqueue: Callable[[str], None] = enqueue_log_validation) -> tuple[DriveLogRecord, bool]:
    """The row of a log whose blob is stored at `blob_key`; returns (log, created) and queues validation
    for a new row. Re-uploading a log that is already valid returns it unchanged; one that was rejected
    (perhaps under the wrong topics) or whose validation never ran (the broker was down) records the new
    topics and is validated again, so no log is ever stuck."""
    with session_scope() as s:
        existing = repo.log_by_sha(s, area_id, sha)
        if existing is not None:
            if existing.status != "valid":
                existing.status, existing.reason, existing.topics = "received", None, topics
                s.commit()
                enqueue(existing.id)
            return existing, False
    try:
        with session_scope() as s:
            row = DriveLogRecord(area_id=area_id, sha256=sha, size_bytes=size, filename=filename, blob_key=blob_key,
                                 status="received", topics=topics)
            s.add(row)
    except IntegrityError:
        # The same file finished uploading concurrently; both callers get that one log.
        with session_scope() as s:
            return repo.log_by_sha(s, area_id, sha), False
    enqueue(row.id)  # only after the commit, so the worker finds the row
    return row, True


def store_spooled_log(area_id: str, spool: Path, sha: str, size: int, filename: str, topics: dict[str, str],
                      enqueue: Callable[[str], None] = enqueue_log_validation) -> tuple[DriveLogRecord, bool]:
    """A file already hashed while it was received (the single-request upload): store it, then record it."""
    with session_scope() as s:
        existing = repo.log_by_sha(s, area_id, sha)
    if existing is None:
        # Stored even when a blob is there already: one without a row was left by a process that died,
        # and writing it again makes it young, so the sweeper leaves it to this upload (workers/sweeper.py).
        get_blob_store().put_file(artifact_keys.log_blob(area_id, sha), spool, consume=True)
    return record_log(area_id, artifact_keys.log_blob(area_id, sha), sha, size, filename, topics, enqueue)


def assemble_upload(upload_id: str) -> str | None:
    """Verify a finished resumable upload and make it a log; returns the log id (None: nothing to do).
    Idempotent: a redelivered task finds the session completed, or redoes the same verification."""
    with session_scope() as s:
        up = repo.upload_by_id(s, upload_id)
        if up is None or up.state != "assembling":
            return up.log_id if up is not None else None
        area_id, protocol, sha, size = up.area_id, up.protocol, up.sha256, up.size_bytes
        filename, topics = up.filename, dict(up.topics or {})
    store = get_blob_store()
    key = artifact_keys.log_blob(area_id, sha)
    try:
        if protocol == "tus":
            _assemble_parts(store, upload_id, key, sha, size)
        else:
            _verify_object(store, upload_id, key, sha, size)
    except StorageError:
        raise  # transient: the task retries with backoff, and the reaper queues it again after that
    except Exception as e:  # a mismatch, or a fault of ours: the client is told, never left waiting
        reason = str(e) if isinstance(e, UploadMismatch) else f"verification failed: {type(e).__name__}: {e}"
        _discard(store, upload_id)
        with session_scope() as s:
            repo.finish_upload(s, upload_id, "failed", reason=reason)
        log.warning("upload %s refused: %s", upload_id, reason)
        return None
    row, _ = record_log(area_id, key, sha, size, filename, topics)
    _discard(store, upload_id)
    with session_scope() as s:
        repo.finish_upload(s, upload_id, "completed", log_id=row.id)
    return row.id


def _check(what: str, sha: str, size: int, got_sha: str, got_size: int) -> None:
    if got_size != size:
        raise UploadMismatch(f"{what} holds {got_size} bytes, the upload declared {size}", size=size)
    if got_sha != sha:
        raise UploadMismatch(f"{what} has sha256 {got_sha}, the upload declared {sha}", sha256=sha)


def _assemble_parts(store: BlobStore, upload_id: str, key: str, sha: str, size: int) -> None:
    parts = _part_chain(store, store.list(artifact_keys.upload_prefix(upload_id)), size)
    # Written even where the content is stored already: see store_spooled_log.
    fd, name = owned_tempfile(upload_spool_dir(get_settings().home_dir), "asm-")
    spool = Path(name)
    try:
        with os.fdopen(fd, "wb") as fh:
            digest, total = _hash_chunks(_read_parts(store, parts), fh)
        _check("the assembled file", sha, size, digest, total)
        store.put_file(key, spool, consume=True)
    finally:
        spool.unlink(missing_ok=True)


def _part_chain(store: BlobStore, keys: list[str], size: int) -> list[str]:
    """The stored parts in file order. Each is named `part-OFFSET-TOKEN`; a second part at one offset is
    a request that lost the race for it and died before removing its copy: the chain that reaches the
    declared size wins, and the sha256 check settles the rest."""
    by_offset: dict[int, list[str]] = {}
    for k in keys:
        name = k.rsplit("/", 1)[-1]
        if name.startswith("part-"):
            by_offset.setdefault(int(name.split("-")[1]), []).append(k)
    chain, offset = [], 0
    while offset < size:
        candidates = by_offset.get(offset, [])
        ends = [(k, offset + store.size(k)) for k in candidates]
        nxt = [(k, end) for k, end in ends if end == size or end in by_offset] or ends
        if not nxt:
            raise UploadMismatch(f"no stored part starts at byte {offset} of {size}", offset=offset)
        key, offset = nxt[0]
        chain.append(key)
    return chain


def _verify_object(store: BlobStore, upload_id: str, key: str, sha: str, size: int) -> None:
    staged = artifact_keys.upload_object(upload_id)
    with store.open_read(staged) as fh:
        digest, total = _hash_chunks(iter(lambda: fh.read(READ_BYTES), b""))
    _check("the uploaded object", sha, size, digest, total)
    store.copy(staged, key)  # inside the bucket: no byte passes through this worker again (even if stored)


def _read_parts(store: BlobStore, parts: list[str]) -> Iterable[bytes]:
    for part in parts:
        with store.open_read(part) as fh:
            yield from iter(lambda fh=fh: fh.read(READ_BYTES), b"")


def _hash_chunks(chunks: Iterable[bytes], out=None) -> tuple[str, int]:  # noqa: ANN001 - a raw file or None
    digest, total = hashlib.sha256(), 0
    for chunk in chunks:
        digest.update(chunk)
        total += len(chunk)
        if out is not None:
            out.write(chunk)
    return digest.hexdigest(), total


def _discard(store: BlobStore, upload_id: str) -> None:
    for key in store.list(artifact_keys.upload_prefix(upload_id)):
        store.delete(key)
