"""Resumable uploads of drive logs (docs/api.md, "Resumable uploads").

- tus 1.0 (core, creation, termination) through the API, on every storage backend:
  `POST /v1/areas/{area}/uploads` creates, `HEAD …/{id}` gives the offset, `PATCH …/{id}` appends a part
  and `DELETE …/{id}` cancels.
- Direct to the bucket, on the S3 backend: `POST …/uploads/direct` creates an S3 multipart upload,
  `GET …/{id}/parts` hands out presigned part URLs (and says which parts the bucket holds), and
  `POST …/{id}/complete` has the bucket assemble them.
- `GET …/{id}` is the session as JSON on both; once a worker has verified the file it names the log.
"""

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
from api.schemas import DirectUploadCreate, UploadPublic
from api.services import resumable
from storage import scoped
from storage.db import session_scope
from storage.models import UploadSession
from storage.settings import Settings

router = APIRouter(prefix="/v1/areas/{area}/uploads", tags=["uploads"])
TUS_VERSION = "1.0.0"
TUS_HEADERS = {"Tus-Resumable": TUS_VERSION, "Cache-Control": "no-store"}


def _tus_version(value: str | None) -> None:
    if value != TUS_VERSION:
        raise ApiError(412, "tus_version", f"this server speaks tus {TUS_VERSION}; send Tus-Resumable: {TUS_VERSION}",
                       headers={"Tus-Version": TUS_VERSION})


def _session(session, principal, area: str, upload_id: str) -> UploadSession:  # noqa: ANN001 - Session, Principal
    principal.require("admin", "uploader")
    row_area = visible_area(session, principal, area)
    up = scoped.upload(session, principal.scope, row_area.id, upload_id)
    if up is None:
        raise not_found("upload", upload_id)
    session.expunge(up)
    return up


def _location(area: str, upload_id: str) -> str:
    return f"/v1/areas/{area}/uploads/{upload_id}"


@router.options("", status_code=204)
def tus_options(area: str, settings: SettingsDep) -> Response:  # noqa: ARG001 - the path names the area
    """tus discovery: the version, the extensions and the largest upload; the same for every area."""
    return Response(status_code=204, headers={**TUS_HEADERS, "Tus-Version": TUS_VERSION,
                                              "Tus-Extension": "creation,termination",
                                              "Tus-Max-Size": str(settings.max_upload_bytes)})


@router.post("", status_code=201, responses={201: {"description": "Created (or the session that already stands "
                                                                 "for this file); Location names it"}})
def create_tus_upload(
    area: str, session: SessionDep, principal: PrincipalDep, settings: SettingsDep,
    tus_resumable: Annotated[str | None, Header()] = None,
    upload_length: Annotated[int | None, Header()] = None,
    upload_metadata: Annotated[str | None, Header()] = None,
) -> Response:
    """tus creation. Upload-Metadata must carry `sha256` (hex) and may carry `filename` and `obstacles_topic`,
    `pose_topic`, `plan_topic`, `metadata_topic`. A file the area already holds is complete at once."""
    principal.require("admin", "uploader")
    row_area = visible_area(session, principal, area)
    _tus_version(tus_resumable)
    meta = resumable.parse_metadata(upload_metadata)
    filename = meta.get("filename", "")
    size, sha = resumable.check_declared(settings, upload_length, meta.get("sha256"), filename)
    topics = {k: meta.get(f"{k}_topic", "") for k in resumable.TOPIC_KEYS}
    up = resumable.create_session(settings, row_area.id, dict(row_area.topics or {}), "tus", size, sha, filename,
                                  topics)
    return Response(status_code=201, headers={**TUS_HEADERS, "Location": _location(area, up.id),
                                              "Upload-Offset": str(up.offset_bytes)})


@router.head("/{upload_id}")
def tus_offset(area: str, upload_id: str, session: SessionDep, principal: PrincipalDep) -> Response:
    up = _session(session, principal, area, upload_id)
    if up.state == "failed":
        return Response(status_code=410, headers=TUS_HEADERS)
    return Response(status_code=200, headers={**TUS_HEADERS, "Upload-Offset": str(up.offset_bytes),
                                              "Upload-Length": str(up.size_bytes)})


@router.patch("/{upload_id}", status_code=204,
              openapi_extra={"requestBody": {"content": {"application/offset+octet-stream": {}}, "required": True}})
async def tus_append(
    area: str, upload_id: str, request: Request, credentials: CredentialsDep, settings: SettingsDep,
    upload_offset: Annotated[int | None, Header(ge=0)] = None,
    tus_resumable: Annotated[str | None, Header()] = None,
    content_type: Annotated[str | None, Header()] = None,
    content_length: Annotated[int | None, Header()] = None,
) -> Response:
    """Append one part at Upload-Offset. An interrupted part is dropped: send it again from the offset HEAD
    gives. The last part hands the file to a worker, which verifies it and makes it a log."""
    up = await run_in_threadpool(_read_session, credentials, settings, area, upload_id)  # the key first
    _tus_version(tus_resumable)
    if (content_type or "").split(";")[0].strip() != "application/offset+octet-stream":
        raise ApiError(415, "content_type", "a tus PATCH body must be Content-Type: application/offset+octet-stream")
    if upload_offset is None:
        raise ApiError(400, "invalid_offset", "a tus PATCH must say where its part starts (Upload-Offset)")
    offset = await resumable.append_part(settings, up, upload_offset, request.stream(), content_length)
    return Response(status_code=204, headers={**TUS_HEADERS, "Upload-Offset": str(offset)})


def _read_session(credentials: Credentials, settings: Settings, area: str, upload_id: str) -> UploadSession:
    # The key is checked in the same thread hop as the session, and no database session stays open while
    # a part streams (as for single-request uploads, api/routers/logs.py).
    with session_scope() as s:
        return _session(s, authenticate_request(s, settings, credentials), area, upload_id)


@router.delete("/{upload_id}", status_code=204)
def tus_cancel(area: str, upload_id: str, session: SessionDep, principal: PrincipalDep,
               settings: SettingsDep) -> Response:
    up = _session(session, principal, area, upload_id)
    resumable.cancel(settings, up)
    return Response(status_code=204, headers=TUS_HEADERS)


@router.get("/{upload_id}", response_model=UploadPublic)
def get_upload(area: str, upload_id: str, session: SessionDep, principal: PrincipalDep) -> UploadSession:
    return _session(session, principal, area, upload_id)


@router.post("/direct", status_code=201, response_model=UploadPublic,
             responses={409: {"description": "The storage backend is not S3"}})
def create_direct_upload(area: str, body: DirectUploadCreate, response: Response, session: SessionDep,
                         principal: PrincipalDep, settings: SettingsDep) -> UploadSession:
    """An S3 multipart upload: fetch part URLs from `…/{id}/parts`, PUT each part to its URL, then
    `POST …/{id}/complete`. A file the area already holds is complete at once."""
    principal.require("admin", "uploader")
    row_area = visible_area(session, principal, area)
    size, sha = resumable.check_declared(settings, body.size_bytes, body.sha256, body.filename)
    topics = {k: getattr(body, f"{k}_topic") or "" for k in resumable.TOPIC_KEYS}
    up = resumable.create_session(settings, row_area.id, dict(row_area.topics or {}), "s3_multipart", size, sha,
                                  body.filename, topics)
    response.headers["Location"] = _location(area, up.id)
    return up


@router.get("/{upload_id}/parts")
def direct_parts(area: str, upload_id: str, session: SessionDep, principal: PrincipalDep, settings: SettingsDep,
                 first: Annotated[int, Query(ge=1, le=10_000)] = 1,
                 count: Annotated[int, Query(ge=1, le=resumable.MAX_URLS_PER_REQUEST)] = 20) -> dict:
    """Presigned PUT URLs for parts `first`… (at most 100 a request), and the parts the bucket holds."""
    return resumable.part_urls(settings, _session(session, principal, area, upload_id), first, count)


@router.post("/{upload_id}/complete", response_model=UploadPublic)
def direct_complete(area: str, upload_id: str, session: SessionDep, principal: PrincipalDep,
                    settings: SettingsDep) -> UploadSession:
    resumable.complete_direct(settings, _session(session, principal, area, upload_id))
    return _session(session, principal, area, upload_id)
