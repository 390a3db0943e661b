"""Logging in with an API key and out again. A failed login counts against the same per-address
limit as an invalid bearer key (api/auth_limits.py), so the form is no way around it.

The cookie is HttpOnly (no script reads it), SameSite=Strict (no other site's page can send it, which
also guards the logout form) and Secure when the dashboard is served over https. A login form posted
from another origin is refused: it would log the browser in under someone else's key."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.responses import RedirectResponse, Response

import api.dashboard.session as tokens
from api.auth_limits import auth_limiter
from api.dashboard.auth import DASHBOARD_ROLES, PageError
from api.dashboard.templating import page
from api.deps import SessionDep, SettingsDep
from storage.api_keys import authenticate

router = APIRouter(prefix="/dashboard", include_in_schema=False)
HOME = "/dashboard"


def safe_next(value: str | None) -> str:
    """Only a dashboard path of this site: never an open redirect to another host."""
    if value and value.startswith("/dashboard") and not value.startswith("//") and "\\" not in value:
        return value
    return HOME


def _same_origin(request: Request) -> None:
    """Fetch metadata first (Sec-Fetch-Site, sent by current browsers whatever the referrer policy);
    else the Origin header, which must be the dashboard's own. "null" is refused: a sandboxed frame or a
    data: page on any site sends it, so it proves nothing (login CSRF). The dashboard's pages are
    served with `Referrer-Policy: same-origin`, so a browser without fetch metadata sends the real
    Origin for its own forms. No Origin at all is no browser's cross-site form."""
    site = request.headers.get("sec-fetch-site")
    origin = request.headers.get("origin")
    if site is not None:
        allowed = site in ("same-origin", "none")
    else:
        allowed = origin in (None, f"{request.url.scheme}://{request.url.netloc}")
    if not allowed:
        raise PageError(403, "Forbidden", "this form can only be posted from the dashboard itself")


@router.get("/login", name="dashboard_login")
def login_form(request: Request, next: str | None = None) -> Response:
    return page(request, "login.html", None, next=safe_next(next))


@router.post("/login")
def login(request: Request, session: SessionDep, settings: SettingsDep, key: Annotated[str, Form(max_length=512)],
          next: Annotated[str, Form(max_length=2000)] = HOME) -> Response:
    _same_origin(request)
    address = request.client.host if request.client else "unknown"
    limiter = auth_limiter(settings)  # the API's: a locked-out address is locked out of both
    wait = limiter.retry_after(address, settings.auth_failures_per_minute)
    if wait is not None:
        raise PageError(429, "Too many failed logins", f"too many invalid API keys from {address}; retry in {wait} s",
                        headers={"Retry-After": str(wait)})
    row = authenticate(session, key.strip())
    if row is None:
        limiter.failed(address)
        return page(request, "login.html", None, status=401, next=safe_next(next),
                    error="invalid or revoked API key")
    if row.role not in DASHBOARD_ROLES:
        raise PageError(403, "Forbidden", f"a {row.role} key cannot open the dashboard; it needs an admin or "
                                          "uploader key")
    response = RedirectResponse(safe_next(next), status_code=303)
    response.set_cookie(tokens.COOKIE, tokens.issue(settings, row.id), max_age=tokens.max_age_s(settings),
                        path="/dashboard", httponly=True, samesite="strict", secure=request.url.scheme == "https")
    return response


@router.post("/logout")
def logout(request: Request) -> Response:
    _same_origin(request)
    response = RedirectResponse(f"{HOME}/login", status_code=303)
    response.delete_cookie(tokens.COOKIE, path="/dashboard", httponly=True, samesite="strict",
                           secure=request.url.scheme == "https")
    return response
