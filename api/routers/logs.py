"""Drive logs: streamed uploads, idempotent by sha256 within an area; list and get."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from sqlalchemy.exc import IntegrityError

from api.deps import PrincipalDep, SessionDep, SettingsDep, visible_area
from api.errors import ApiError, not_found
from api.schemas import LogPublic
from api.services.uploads import spool_upload
from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.models import DriveLogRecord
from workers.pipeline import enqueue_log_validation

router = APIRouter(prefix="/v1/areas/{area}/logs", tags=["logs"])


@router.post("", response_model=LogPublic, status_code=201,
             responses={200: {"description": "Already uploaded: the existing log", "model": LogPublic},
                        413: {"description": "Larger than the configured maximum"}},
             openapi_extra={"requestBody": {"content": {"application/octet-stream": {}}, "required": True}})
async def upload_log(
    area: str, request: Request, response: Response, session: SessionDep, principal: PrincipalDep,
    settings: SettingsDep,
    filename: Annotated[str, Query(max_length=255)] = "",
    obstacles_topic: Annotated[str | None, Query(max_length=255)] = None,
    pose_topic: Annotated[str | None, Query(max_length=255)] = None,
    plan_topic: Annotated[str | None, Query(max_length=255)] = None,
    metadata_topic: Annotated[str | None, Query(max_length=255)] = None,
    content_length: Annotated[int | None, Header()] = None,
) -> DriveLogRecord:
    """Upload one MCAP drive log as the raw request body. It is validated asynchronously: poll the log
    until its status is `valid` or `rejected` (with the reason)."""
    principal.require("admin", "uploader")
    row_area = visible_area(session, principal, area)
    if content_length is not None and content_length > settings.max_upload_bytes:
        raise ApiError(413, "too_large", f"upload of {content_length} bytes exceeds the maximum of "
                                         f"{settings.max_upload_bytes} bytes")
    path, sha, size = await spool_upload(request.stream(), settings.home_dir, settings.max_upload_bytes)
    try:
        existing = repo.log_by_sha(session, row_area.id, sha)
        if existing is not None:
            response.status_code = 200
            return existing
        key = f"logs/{row_area.id}/{sha}.mcap"
        await run_in_threadpool(get_blob_store().put_file, key, path)
    finally:
        path.unlink(missing_ok=True)
    topics = dict(row_area.topics or {})
    overrides = {"obstacles": obstacles_topic, "pose": pose_topic, "plan": plan_topic, "metadata": metadata_topic}
    topics.update({k: v for k, v in overrides.items() if v})
    row = DriveLogRecord(area_id=row_area.id, sha256=sha, size_bytes=size, filename=filename, blob_key=key,
                         status="received", topics=topics)
    session.add(row)
    try:
        session.commit()  # enqueue only after the row is visible to the worker
    except IntegrityError:
        # The same file finished uploading concurrently; both callers get that one log.
        session.rollback()
        response.status_code = 200
        return repo.log_by_sha(session, row_area.id, sha)
    enqueue_log_validation(row.id)
    return row


@router.get("", response_model=list[LogPublic])
def list_logs(
    area: str, session: SessionDep, principal: PrincipalDep,
    status: Annotated[str | None, Query(pattern="^(received|validating|valid|rejected)$")] = None,
) -> list[DriveLogRecord]:
    principal.require("admin", "uploader")
    return repo.list_logs(session, visible_area(session, principal, area).id, status)


@router.get("/{log_id}", response_model=LogPublic)
def get_log(area: str, log_id: str, session: SessionDep, principal: PrincipalDep) -> DriveLogRecord:
    principal.require("admin", "uploader")
    row_area = visible_area(session, principal, area)
    row = repo.log_by_id(session, log_id)
    if row is None or row.area_id != row_area.id:
        raise not_found("log", log_id)
    return row
