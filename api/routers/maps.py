"""Area maps: upload a new version in any supported format; list and get versions."""

from __future__ import annotations

import hashlib
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

from api.deps import PrincipalDep, SessionDep, SettingsDep, visible_area
from api.errors import ApiError, not_found
from api.schemas import MapVersionPublic
from core.maps.io import detect_format, load_map, map_summary
from core.maps.json_format import dump_lane_graph_json
from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.models import MapVersion

router = APIRouter(prefix="/v1/areas/{area}/maps", tags=["maps"])
upload_router = APIRouter(prefix="/v1/areas/{area}", tags=["maps"])

MAX_MAP_BYTES = 256 * 1024 * 1024

MapFormat = Literal["fleetcast-json", "commonroad", "lanelet2"]


@upload_router.put("/map", response_model=MapVersionPublic, status_code=201,
                   openapi_extra={"requestBody": {"content": {"application/octet-stream": {}}, "required": True}})
async def upload_map(
    area: str, request: Request, session: SessionDep, principal: PrincipalDep, settings: SettingsDep,
    format: Annotated[MapFormat | None, Query(description="Source format; detected when omitted")] = None,
) -> MapVersion:
    """Upload a map version: Fleetcast JSON lane graph, CommonRoad XML 2020a or Lanelet2 OSM."""
    principal.require("admin", "uploader")
    row_area = visible_area(session, principal, area)
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_MAP_BYTES:
            raise ApiError(413, "too_large", f"map exceeds {MAX_MAP_BYTES} bytes")
        chunks.append(chunk)
    data = b"".join(chunks)
    if not data:
        raise ApiError(400, "empty_body", "the request body must hold the map file")
    graph = await run_in_threadpool(load_map, data, format)
    normalised = dump_lane_graph_json(graph)
    version = repo.next_map_version(session, row_area.id)
    key = f"maps/{row_area.id}/{version}.json"
    await run_in_threadpool(get_blob_store().put_bytes, key, normalised)
    detected = format or detect_format(data)
    row = MapVersion(area_id=row_area.id, version=version, source_format=detected,
                     sha256=hashlib.sha256(data).hexdigest(), blob_key=key, summary=map_summary(graph))
    session.add(row)
    session.flush()
    return row


@router.get("", response_model=list[MapVersionPublic])
def list_maps(area: str, session: SessionDep, principal: PrincipalDep) -> list[MapVersion]:
    principal.require("admin", "uploader")
    return repo.map_versions(session, visible_area(session, principal, area).id)


@router.get("/{version}", response_model=MapVersionPublic)
def get_map(area: str, version: int, session: SessionDep, principal: PrincipalDep) -> MapVersion:
    principal.require("admin", "uploader")
    row = repo.map_version(session, visible_area(session, principal, area).id, version)
    if row is None:
        raise not_found("map version", str(version))
    return row


@router.get("/{version}/lane-graph", response_class=Response,
            responses={200: {"content": {"application/json": {}}}})
def get_lane_graph(area: str, version: int, session: SessionDep, principal: PrincipalDep) -> Response:
    """The map version as a Fleetcast JSON lane graph (normalised from whatever was uploaded)."""
    principal.require("admin", "uploader")
    row = repo.map_version(session, visible_area(session, principal, area).id, version)
    if row is None:
        raise not_found("map version", str(version))
    return Response(get_blob_store().get_bytes(row.blob_key), media_type="application/json")
