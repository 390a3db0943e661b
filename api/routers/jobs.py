"""Jobs: start the pipeline on an area's logs, follow its stages, cancel and retry."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from fastapi.concurrency import run_in_threadpool
from sqlalchemy.orm import Session

from api.deps import (
    Credentials,
    CredentialsDep,
    Principal,
    PrincipalDep,
    SessionDep,
    SettingsDep,
    authenticate_request,
    visible_area,
)
from api.errors import not_found
from api.pagination import PageDep
from api.schemas import JobCreate, JobPublic
from api.services import jobs as service
from storage import repositories as repo
from storage import scoped
from storage.db import session_scope
from storage.models import Job
from storage.settings import Settings

area_router = APIRouter(prefix="/v1/areas/{area}/jobs", tags=["jobs"])
router = APIRouter(prefix="/v1/jobs", tags=["jobs"])


@area_router.post("", response_model=JobPublic, status_code=202)
def start_job(area: str, body: JobCreate, session: SessionDep, principal: PrincipalDep,
              settings: SettingsDep) -> JobPublic:
    principal.require("admin", "uploader")
    row_area = visible_area(session, principal, area)
    job = service.create_job(session, settings, row_area, body, principal)
    return service.job_public(job, row_area.name)


@area_router.get("", response_model=list[JobPublic])
def list_jobs(area: str, session: SessionDep, principal: PrincipalDep, page: PageDep, request: Request,
              response: Response) -> list[JobPublic]:
    """The area's jobs, newest first, a page at a time (api/pagination.py)."""
    principal.require("admin", "uploader")
    row_area = visible_area(session, principal, area)
    rows = page.cut(repo.list_jobs(session, row_area.id, page.fetch(), page.after), request, response)
    return [service.job_public(j, row_area.name) for j in rows]


def _visible_job(session: Session, principal: Principal, job_id: str) -> tuple[Job, str]:
    found = scoped.job(session, principal.scope, job_id) if principal.role != "vehicle" else None
    if found is None:
        raise not_found("job", job_id)
    return found[0], found[1].name


@router.get("/{job_id}", response_model=JobPublic)
async def get_job(job_id: str, credentials: CredentialsDep, settings: SettingsDep) -> JobPublic:
    # Status polls are the API's most frequent request (every client following a job, every 0.5 s).
    # Session, key check, read and serialisation share one threadpool hop instead of five, so a poll
    # waits for a thread once, which is what keeps it fast while uploads keep the process busy.
    return await run_in_threadpool(_read_job, credentials, settings, job_id)


def _read_job(credentials: Credentials, settings: Settings, job_id: str) -> JobPublic:
    with session_scope() as session:
        principal = authenticate_request(session, settings, credentials)
        job, area_name = _visible_job(session, principal, job_id)
        return service.job_public(job, area_name)


@router.post("/{job_id}/cancel", response_model=JobPublic)
def cancel_job(job_id: str, session: SessionDep, principal: PrincipalDep) -> JobPublic:
    job, area_name = _visible_job(session, principal, job_id)
    return service.job_public(service.cancel_job(session, job), area_name)


@router.post("/{job_id}/retry", response_model=JobPublic, status_code=202)
def retry_job(job_id: str, session: SessionDep, principal: PrincipalDep, settings: SettingsDep) -> JobPublic:
    job, area_name = _visible_job(session, principal, job_id)
    return service.job_public(service.retry_job(session, settings, job), area_name)
