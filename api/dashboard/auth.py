"""Who is looking at the dashboard: the key named by the session cookie, re-read from the database on
every request (a revoked key is logged out at once), with the API's roles and area scoping. Vehicle
keys get 403; objects of areas outside a key's scope answer exactly like missing ones (404)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session

import api.dashboard.session as tokens
from api.deps import Principal, SessionDep, SettingsDep
from storage import scoped
from storage.models import ApiKey, Area, Bundle, Job
from storage.settings import Settings

DASHBOARD_ROLES = ("admin", "uploader")


class LoginRequired(Exception):
    """No valid session: pages redirect to the login form, JSON endpoints answer 401."""

    def __init__(self, next_path: str, json: bool = False) -> None:
        self.next_path, self.json = next_path, json
        super().__init__("login required")


class PageError(Exception):
    """An error page (403, 404, 429) with a message a person can act on."""

    def __init__(self, status: int, title: str, message: str, headers: dict[str, str] | None = None) -> None:
        self.status, self.title, self.message, self.headers = status, title, message, headers
        super().__init__(message)


def principal_from_cookie(request: Request, session: Session, settings: Settings, json: bool) -> Principal:
    token = request.cookies.get(tokens.COOKIE)
    key_id = tokens.key_id(settings, token) if token else None
    row = session.get(ApiKey, key_id) if key_id else None
    if row is None or row.revoked_at is not None:
        raise LoginRequired(request.url.path, json=json)
    if row.role not in DASHBOARD_ROLES:
        raise PageError(403, "Forbidden", f"a {row.role} key cannot open the dashboard; it needs an admin or "
                                          "uploader key")
    return Principal(row.id, row.role, tuple(row.areas))


def page_principal(request: Request, session: SessionDep, settings: SettingsDep) -> Principal:
    return principal_from_cookie(request, session, settings, json=False)


def json_principal(request: Request, session: SessionDep, settings: SettingsDep) -> Principal:
    return principal_from_cookie(request, session, settings, json=True)


ViewerDep = Annotated[Principal, Depends(page_principal)]
JsonViewerDep = Annotated[Principal, Depends(json_principal)]


def _missing(what: str, ident: str) -> PageError:
    return PageError(404, "Not found", f"{what} {ident!r} not found (or not visible to this key)")


def visible_area(session: Session, viewer: Principal, name: str) -> Area:
    area = scoped.area(session, viewer.scope, name)
    if area is None:
        raise _missing("area", name)
    return area


def visible_job(session: Session, viewer: Principal, job_id: str) -> tuple[Job, Area]:
    found = scoped.job(session, viewer.scope, job_id)
    if found is None:
        raise _missing("job", job_id)
    return found


def visible_bundle(session: Session, viewer: Principal, bundle_id: str) -> tuple[Bundle, Area]:
    found = scoped.bundle(session, viewer.scope, bundle_id)
    if found is None:
        raise _missing("bundle", bundle_id)
    return found
