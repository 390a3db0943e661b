"""Drive logs: streamed uploads, idempotent by sha256 within an area; list and get."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from api.deps import (
    Credentials,
    CredentialsDep,
    PrincipalDep,
    SessionDep,
    SettingsDep,
    authenticate_request,
    visible_area,
)
from api.errors import ApiError, not_found
from api.pagination import PageDep
from api.schemas import LogPublic
from api.services.ingest_limit import ingest_limiter
from api.services.queueing import enqueue_validation
from api.services.uploads import spool_upload
from core.logs.validate import printable
from storage import repositories as repo
from storage import scoped
from storage.db import session_scope
from storage.models import DriveLogRecord
from storage.settings import Settings
from workers import log_deletion
from workers.ingest import store_spooled_log
from workers.pipeline import enqueue_log_validation

router = APIRouter(prefix="/v1/areas/{area}/logs", tags=["logs"])
MAX_FILENAME_CHARS = 255


@router.post("", response_model=LogPublic, status_code=201,
             responses={200: {"description": "Already uploaded: the existing log", "model": LogPublic},
                        413: {"description": "Larger than the configured maximum"}},
             openapi_extra={"requestBody": {"content": {"application/octet-stream": {}}, "required": True}})
async def upload_log(
    area: str, request: Request, response: Response, credentials: CredentialsDep, settings: SettingsDep,
    filename: Annotated[str, Query(max_length=MAX_FILENAME_CHARS)] = "",
    obstacles_topic: Annotated[str | None, Query(max_length=255)] = None,
    pose_topic: Annotated[str | None, Query(max_length=255)] = None,
    plan_topic: Annotated[str | None, Query(max_length=255)] = None,
    metadata_topic: Annotated[str | None, Query(max_length=255)] = None,
    content_length: Annotated[int | None, Header()] = None,
) -> DriveLogRecord:
    """Upload one MCAP drive log as the raw request body. It is validated asynchronously: poll the log
    until its status is `valid` or `rejected` (with the reason)."""
    # The key is checked in the same thread hop as the area, and no database session stays open while
    # the body streams: five long uploads must not hold five pooled connections that polls wait for.
    area_id, topics = await run_in_threadpool(_area_and_topics, credentials, settings, area)
    if filename and not printable(filename, MAX_FILENAME_CHARS):
        raise ApiError(422, "invalid_filename", "filename must be printable text: no control or format characters "
                                                "(newlines, NUL, ESC, bidirectional overrides)")
    if content_length is not None and content_length > settings.max_upload_bytes:
        raise ApiError(413, "too_large", f"upload of {content_length} bytes exceeds the maximum of "
                                         f"{settings.max_upload_bytes} bytes")
    overrides = {"obstacles": obstacles_topic, "pose": pose_topic, "plan": plan_topic, "metadata": metadata_topic}
    topics.update({k: v for k, v in overrides.items() if v})
    path, sha, size = await spool_upload(request.stream(), settings.home_dir, settings.max_upload_bytes,
                                         ingest_limiter(settings))
    try:
        row, created = await run_in_threadpool(_register, area_id, path, sha, size, filename, topics)
    finally:
        path.unlink(missing_ok=True)
    if not created:
        response.status_code = 200
    return row


def _register(area_id: str, path, sha: str, size: int, filename: str,  # noqa: ANN001 - a Path
              topics: dict[str, str]) -> tuple[DriveLogRecord, bool]:
    # A broker failure leaves the stored log `received`; the client is told to upload it again.
    return store_spooled_log(area_id, path, sha, size, filename, topics,
                             lambda log_id: enqueue_validation(enqueue_log_validation, "log", log_id))


def _area_and_topics(credentials: Credentials, settings: Settings, area: str) -> tuple[str, dict[str, str]]:
    with session_scope() as s:
        principal = authenticate_request(s, settings, credentials)
        principal.require("admin", "uploader")
        row = visible_area(s, principal, area)
        return row.id, dict(row.topics or {})


@router.get("", response_model=list[LogPublic])
def list_logs(
    area: str, session: SessionDep, principal: PrincipalDep, page: PageDep, request: Request, response: Response,
    status: Annotated[str | None, Query(pattern="^(received|validating|valid|rejected)$")] = None,
) -> list[DriveLogRecord]:
    """The area's logs, oldest first, a page at a time (api/pagination.py)."""
    principal.require("admin", "uploader")
    rows = repo.list_logs(session, visible_area(session, principal, area).id, status, page.fetch(), page.after)
    return page.cut(rows, request, response)


@router.get("/{log_id}", response_model=LogPublic)
def get_log(area: str, log_id: str, session: SessionDep, principal: PrincipalDep) -> DriveLogRecord:
    principal.require("admin", "uploader")
    row_area = visible_area(session, principal, area)
    row = scoped.logs(session, principal.scope, row_area.id, [log_id]).get(log_id)
    if row is None:
        raise not_found("log", log_id)
    return row


@router.delete("/{log_id}", status_code=204, responses={409: {"description": "A queued or running job reads it"}})
def delete_log(area: str, log_id: str, session: SessionDep, principal: PrincipalDep) -> Response:
    """Delete the log, its blob and its feature tables (unless another log has the same content). Bundles
    already built keep its id and sha256 in their manifest; their report marks it deleted."""
    principal.require("admin", "uploader")
    row_area = visible_area(session, principal, area)
    if scoped.logs(session, principal.scope, row_area.id, [log_id]).get(log_id) is None:
        raise not_found("log", log_id)
    session.rollback()  # the deletion runs in its own transaction
    try:
        log_deletion.delete_log(log_id)
    except log_deletion.LogInUse as e:
        raise ApiError(409, "log_in_use", e.message, **e.where) from e
    return Response(status_code=204)
