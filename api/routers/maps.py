"""Area maps: upload a new version in any supported format; list and get versions."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

from api.deps import Principal, PrincipalDep, SessionDep, SettingsDep, visible_area
from api.errors import ApiError, not_found
from api.schemas import MapVersionPublic
from api.services.ingest_limit import ingest_limiter
from api.services.maps import register_map
from api.services.uploads import spool_upload
from core.maps.import_options import MAX_PROJECTION_CHARS, MapImportOptions
from core.maps.limits import MAX_MAP_BYTES
from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.db import session_scope
from storage.models import MapVersion

router = APIRouter(prefix="/v1/areas/{area}/maps", tags=["maps"])
upload_router = APIRouter(prefix="/v1/areas/{area}", tags=["maps"])

MapFormat = Literal["fleetcast-json", "commonroad", "lanelet2"]


@upload_router.put("/map", response_model=MapVersionPublic, status_code=202,
                   responses={200: {"description": "Identical to the newest version: that version",
                                    "model": MapVersionPublic},
                              413: {"description": "Larger than the map size limit"}},
                   openapi_extra={"requestBody": {"content": {"application/octet-stream": {}}, "required": True}})
async def upload_map(
    area: str, request: Request, response: Response, principal: PrincipalDep, settings: SettingsDep,
    format: Annotated[MapFormat | None, Query(description="Source format; detected when omitted")] = None,
    strict: Annotated[bool, Query(description="Reject the whole map where an element needs repairing or skipping "
                                              "(default: repair or skip it and list it in the import report)")] = False,
    projection: Annotated[str | None, Query(min_length=1, max_length=MAX_PROJECTION_CHARS,
                                            description="CRS of a Lanelet2 map's lat/lon nodes: a proj string, "
                                                        "EPSG:326xx (UTM) or WKT")] = None,
    offset_x: Annotated[float, Query(allow_inf_nan=False, ge=-1e8, le=1e8,
                                     description="Metres subtracted from the projected x")] = 0.0,
    offset_y: Annotated[float, Query(allow_inf_nan=False, ge=-1e8, le=1e8,
                                     description="Metres subtracted from the projected y")] = 0.0,
) -> MapVersion:
    """Upload a map version: Fleetcast JSON lane graph, CommonRoad XML 2020a (optionally gzipped) or
    Lanelet2 OSM. The version is `received`; a worker parses and validates it, and it becomes `valid` or
    `rejected` with the reason naming the element. Poll the version. Jobs use the newest valid version,
    so a rejected upload leaves the area's map as it was. What a tolerant import repaired or skipped is
    the valid version's `summary.import_report`."""
    principal.require("admin", "uploader")
    options = MapImportOptions(strict=strict, projection=projection, offset_x=offset_x, offset_y=offset_y)
    area_id = await run_in_threadpool(_visible_area_id, principal, area)
    # Streamed to disk, never held in memory; the API parses nothing (docs/map-format.md, "Limits").
    path, sha, size = await spool_upload(request.stream(), settings.home_dir, MAX_MAP_BYTES,
                                         ingest_limiter(settings))
    try:
        if size == 0:
            raise ApiError(400, "empty_body", "the request body must hold the map file")
        row, created = await run_in_threadpool(register_map, area_id, path, sha, format, options)
    finally:
        path.unlink(missing_ok=True)
    if not created:
        response.status_code = 200
    return row


def _visible_area_id(principal: Principal, area: str) -> str:
    with session_scope() as s:
        return visible_area(s, principal, area).id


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
    if row.blob_key is None:
        raise ApiError(409, "map_not_valid", f"map version {version} is {row.status}; only a valid version has "
                                             "a lane graph", version=version, map_status=row.status)
    return Response(get_blob_store().get_bytes(row.blob_key), media_type="application/json")
