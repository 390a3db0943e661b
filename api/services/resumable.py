"""Resumable uploads (docs/api.md, "Resumable uploads"): sessions, tus parts, and direct S3 multipart.

A session is created with the file's size and sha256, so a file the area already holds is answered at
once (deduplication holds on every path) and an unfinished session for the same file is resumed rather
than duplicated. tus parts stream through the API to the blob store, one stored part per PATCH; S3 parts
go straight to the bucket on presigned URLs. Either way the finished file is handed to a worker, which
reads it back and checks the declared size and sha256 before it becomes a log (workers/ingest.py)."""

from __future__ import annotations

import base64
import re
import secrets
from collections.abc import AsyncIterator
from datetime import timedelta
from pathlib import Path

from fastapi.concurrency import run_in_threadpool
from starlette.requests import ClientDisconnect

from api.errors import ApiError
from api.services.ingest_limit import ingest_limiter
from api.services.queueing import enqueue_validation
from api.services.uploads import spool_upload
from core.logs.validate import printable
from storage import artifact_keys
from storage import repositories as repo
from storage.blobs import direct_uploads, get_blob_store
from storage.db import session_scope
from storage.models import UploadSession, utcnow
from storage.s3_multipart import MAX_PARTS, StoredPart
from storage.settings import Settings
from workers.pipeline import enqueue_upload_assembly

SHA256 = re.compile(r"^[0-9a-f]{64}$")
TOPIC_KEYS = ("obstacles", "pose", "plan", "metadata")
MAX_METADATA_CHARS = 4096
MAX_URLS_PER_REQUEST = 100


def parse_metadata(header: str | None) -> dict[str, str]:
    """tus Upload-Metadata: comma-separated `key base64value` pairs."""
    if not header:
        return {}
    if len(header) > MAX_METADATA_CHARS:
        raise ApiError(400, "invalid_metadata", f"Upload-Metadata is longer than {MAX_METADATA_CHARS} characters")
    out: dict[str, str] = {}
    for pair in header.split(","):
        key, _, value = pair.strip().partition(" ")
        try:
            out[key] = base64.b64decode(value, validate=True).decode() if value else ""
        except (ValueError, UnicodeDecodeError) as e:
            raise ApiError(400, "invalid_metadata", f"Upload-Metadata value of {key!r} is not base64 UTF-8 text") from e
    return out


def check_declared(settings: Settings, size: int | None, sha: str | None, filename: str) -> tuple[int, str]:
    if size is None or size <= 0:
        raise ApiError(400, "invalid_length", "the upload must declare its length in bytes (Upload-Length, size_bytes)")
    if size > settings.max_upload_bytes:
        raise ApiError(413, "too_large", f"upload of {size} bytes exceeds the maximum of {settings.max_upload_bytes} "
                                         "bytes")
    sha = (sha or "").lower()
    if not SHA256.match(sha):
        raise ApiError(400, "invalid_sha256", "the upload must declare the file's sha256 as 64 hex digits "
                                              "(Upload-Metadata `sha256`, or `sha256` in the body)")
    if filename and not printable(filename, 255):
        raise ApiError(422, "invalid_filename", "filename must be printable text of at most 255 characters")
    return size, sha


def create_session(settings: Settings, area_id: str, area_topics: dict[str, str], protocol: str, size: int,
                   sha: str, filename: str, topics: dict[str, str]) -> UploadSession:
    """A new session, or the one that already stands for this file: completed at once where the area
    holds the file, the unfinished one where an upload of it is under way."""
    merged = {**area_topics, **{k: v for k, v in topics.items() if v}}
    multipart = _multipart(settings) if protocol == "s3_multipart" else None  # refused before anything is stored
    now = utcnow()
    with session_scope() as s:
        existing = repo.log_by_sha(s, area_id, sha)
        if existing is not None and existing.status == "valid":
            row = UploadSession(area_id=area_id, protocol=protocol, state="completed", filename=filename,
                                topics=merged, size_bytes=size, sha256=sha, offset_bytes=size, log_id=existing.id,
                                expires_at=now)
            s.add(row)
            s.flush()
            s.expunge(row)
            return row
        resumed = repo.open_upload_by_sha(s, area_id, sha, protocol, size)
        if resumed is not None:
            s.expunge(resumed)
            return resumed
        if repo.count_open_uploads(s, area_id) >= settings.max_open_uploads_per_area:
            raise ApiError(429, "too_many_uploads", f"the area has {settings.max_open_uploads_per_area} unfinished "
                           "uploads: finish or cancel one first", headers={"Retry-After": "60"})
        row = UploadSession(area_id=area_id, protocol=protocol, filename=filename, topics=merged, size_bytes=size,
                            sha256=sha, expires_at=now + timedelta(seconds=settings.upload_session_ttl_s))
        if protocol == "s3_multipart":
            row.part_bytes = direct_part_bytes(settings, size)
            row.part_count = -(-size // row.part_bytes)
        s.add(row)
        s.flush()
        if multipart is not None:
            row.s3_upload_id = multipart.create(artifact_keys.upload_object(row.id))
        s.flush()
        s.expunge(row)
        return row


def direct_part_bytes(settings: Settings, size: int) -> int:
    """The configured part size, grown where the file would need more parts than S3 allows."""
    return max(settings.direct_part_bytes, -(-size // MAX_PARTS))


async def append_part(settings: Settings, up: UploadSession, offset: int, stream: AsyncIterator[bytes],
                      content_length: int | None) -> int:
    """Store one tus PATCH body as the part at `offset`; returns the new offset. An interrupted body is
    dropped whole: the client sends that part again from the unchanged offset."""
    if up.state != "open":
        raise ApiError(409 if up.state == "assembling" else 410, "upload_closed", f"upload {up.id} is {up.state}"
                       + (f": {up.reason}" if up.reason else ""))
    if offset != up.offset_bytes:
        raise ApiError(409, "offset_mismatch", f"Upload-Offset {offset} is not the upload's offset {up.offset_bytes}: "
                       "ask for it with HEAD and send from there", headers={"Upload-Offset": str(up.offset_bytes)})
    room = min(settings.upload_part_max_bytes, up.size_bytes - offset)
    if content_length is not None and content_length > room:
        raise ApiError(413, "part_too_large", f"a part may hold at most {room} bytes here (the remaining length, "
                                              f"and at most {settings.upload_part_max_bytes} per request)")
    try:
        path, _, size = await spool_upload(stream, settings.home_dir, room, ingest_limiter(settings))
    except ClientDisconnect as e:  # the link dropped mid-part: expected here, and nothing was stored
        raise ApiError(400, "interrupted", f"the part at offset {offset} was interrupted; send it again") from e
    key = f"{artifact_keys.upload_part(up.id, offset)}-{secrets.token_hex(4)}"
    try:
        store = get_blob_store()
        await run_in_threadpool(store.put_file, key, path, True)
        moved = await run_in_threadpool(_advance, settings, up.id, offset, offset + size)
        if not moved:  # another request stored this offset first: ours is a duplicate
            await run_in_threadpool(store.delete, key)
            raise ApiError(409, "offset_mismatch", "another request stored this part first: ask for the offset again")
    finally:
        Path(path).unlink(missing_ok=True)
    if offset + size == up.size_bytes:
        await run_in_threadpool(hand_over, up.id)
    return offset + size


def _advance(settings: Settings, upload_id: str, offset: int, to: int) -> bool:
    with session_scope() as s:
        expires = utcnow() + timedelta(seconds=settings.upload_session_ttl_s)
        return repo.advance_upload(s, upload_id, offset, to, expires)


def hand_over(upload_id: str) -> None:
    """The whole file is stored: a worker verifies it and makes it a log."""
    with session_scope() as s:
        claimed = repo.claim_upload_assembly(s, upload_id)
    if claimed:
        enqueue_validation(enqueue_upload_assembly, "upload", upload_id)


def _multipart(settings: Settings):  # noqa: ANN202 - storage.s3_multipart.S3Multipart
    multipart = direct_uploads(settings)
    if multipart is None:
        raise ApiError(409, "direct_unavailable", "direct-to-bucket uploads need the S3 storage backend; use the "
                                                  "resumable tus upload at POST /v1/areas/{area}/uploads instead")
    return multipart


def part_urls(settings: Settings, up: UploadSession, first: int, count: int) -> dict:
    """Presigned URLs for parts `first`..`first+count-1`, and the parts the bucket already holds."""
    if up.protocol != "s3_multipart":
        raise ApiError(409, "not_direct", f"upload {up.id} is a tus upload: send its parts with PATCH")
    multipart = _multipart(settings)
    key = artifact_keys.upload_object(up.id)
    stored = multipart.parts(key, up.s3_upload_id) if up.state == "open" else []
    last = min(up.part_count, first + min(count, MAX_URLS_PER_REQUEST) - 1)
    urls = {str(n): multipart.presign_part(key, up.s3_upload_id, n, settings.presigned_url_lifetime_s)
            for n in range(first, last + 1)} if up.state == "open" else {}
    return {"part_bytes": up.part_bytes, "part_count": up.part_count, "expires_in_s": settings.presigned_url_lifetime_s,
            "stored": [{"number": p.number, "size": p.size} for p in stored], "urls": urls}


def complete_direct(settings: Settings, up: UploadSession) -> None:
    """Ask the bucket to assemble the parts (after checking they are all there, each of the right size),
    then hand the object to a worker."""
    if up.protocol != "s3_multipart":
        raise ApiError(409, "not_direct", f"upload {up.id} is a tus upload: it completes with its last PATCH")
    if up.state != "open":
        return  # completed or handed over already: completing twice is not an error
    multipart = _multipart(settings)
    key = artifact_keys.upload_object(up.id)
    stored = {p.number: p for p in multipart.parts(key, up.s3_upload_id)}
    missing = [n for n in range(1, up.part_count + 1) if n not in stored]
    if missing:
        raise ApiError(409, "parts_missing", f"{len(missing)} of {up.part_count} parts are not in the bucket yet, "
                       f"the first being part {missing[0]}", missing=missing[:MAX_URLS_PER_REQUEST])
    wrong = [p for p in stored.values() if p.size != _expected_size(up, p.number)]
    if wrong:
        raise ApiError(409, "part_size", f"part {wrong[0].number} holds {wrong[0].size} bytes, not "
                       f"{_expected_size(up, wrong[0].number)}: upload it again", part=wrong[0].number)
    parts: list[StoredPart] = [stored[n] for n in range(1, up.part_count + 1)]
    multipart.complete(key, up.s3_upload_id, parts)
    hand_over(up.id)


def _expected_size(up: UploadSession, number: int) -> int:
    return up.part_bytes if number < up.part_count else up.size_bytes - up.part_bytes * (up.part_count - 1)


def cancel(settings: Settings, up: UploadSession) -> None:
    """tus termination: an unfinished session and its stored parts go."""
    if up.state != "open":
        raise ApiError(409, "upload_closed", f"upload {up.id} is {up.state}: only an unfinished upload can be "
                                             "cancelled")
    with session_scope() as s:
        row = repo.upload_by_id(s, up.id)
        row.state, row.reason = "failed", "cancelled by the client"
    store = get_blob_store()
    for key in store.list(artifact_keys.upload_prefix(up.id)):
        store.delete(key)
    if up.protocol == "s3_multipart" and up.s3_upload_id:
        _multipart(settings).abort(artifact_keys.upload_object(up.id), up.s3_upload_id)
