"""Areas: geo-fenced operating areas, each with its maps, logs, jobs and bundles."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy.exc import IntegrityError

from api.deps import PrincipalDep, SessionDep, visible_area
from api.errors import ApiError
from api.schemas import AreaCreate, AreaDeletion, AreaPublic, AreaUpdate
from core.logs.contract import Topics
from core.logs.validate import check_topics
from storage import scoped
from storage.models import Area
from workers import area_deletion

router = APIRouter(prefix="/v1/areas", tags=["areas"])


@router.post("", response_model=AreaPublic, status_code=201)
def create_area(body: AreaCreate, session: SessionDep, principal: PrincipalDep) -> Area:
    principal.require("admin")
    # The reader tells channels apart by topic alone: equal topics would reject every log of the area.
    check_topics(Topics(**body.topics.model_dump()))
    area = Area(name=body.name, description=body.description, geofence=[list(p) for p in body.geofence],
                origin_lat=body.origin_lat, origin_lon=body.origin_lon, topics=body.topics.model_dump(),
                job_budget_hours=body.job_budget_hours, retention_days=body.retention_days)
    session.add(area)
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        if scoped.area_being_deleted(session, principal.scope, body.name):
            raise ApiError(409, "area_deleting", f"area {body.name!r} is being deleted; create it again once "
                           "its deletion has finished") from None
        raise ApiError(409, "conflict", f"area {body.name!r} already exists") from None
    return area


@router.get("", response_model=list[AreaPublic])
def list_areas(session: SessionDep, principal: PrincipalDep) -> list[Area]:
    return scoped.areas(session, principal.scope)


@router.get("/{area}", response_model=AreaPublic)
def get_area(area: str, session: SessionDep, principal: PrincipalDep) -> Area:
    return visible_area(session, principal, area)


@router.patch("/{area}", response_model=AreaPublic)
def update_area(area: str, body: AreaUpdate, session: SessionDep, principal: PrincipalDep) -> Area:
    """Change an area's description, its job budget or its log retention (admin)."""
    principal.require("admin")
    row = visible_area(session, principal, area)
    if "description" in body.model_fields_set and body.description is not None:
        row.description = body.description
    if "job_budget_hours" in body.model_fields_set:
        row.job_budget_hours = body.job_budget_hours
    if "retention_days" in body.model_fields_set:
        row.retention_days = body.retention_days
    session.commit()
    return row


@router.delete("/{area}", status_code=202, response_model=AreaDeletion,
               responses={409: {"description": "A queued or running job needs the area"}})
def delete_area(area: str, session: SessionDep, principal: PrincipalDep) -> AreaDeletion:
    """Delete the area with everything of it: logs, maps, uploads, jobs, bundles, and the data derived
    from them that no other area shares (admin). From this answer on the area is gone for every caller;
    a worker removes its data. Refused while one of its jobs, or a job that trains on its logs or starts
    from its bundles, is queued or running."""
    principal.require("admin")
    row = visible_area(session, principal, area)
    area_id = row.id
    session.rollback()  # the deletion is accepted in its own transaction
    try:
        area_deletion.begin(area_id)
    except area_deletion.AreaInUse as e:
        raise ApiError(409, "area_in_use", e.message, **e.where) from e
    return AreaDeletion(area=area, id=area_id, state="deleting")
