"""Server-rendered pages: Jinja2 templates (autoescaped), a few number filters, and the dashboard's
Content-Security-Policy.

The API's default policy allows nothing (api/security_headers.py), which would block the dashboard's
own stylesheet, script and plot images. Dashboard pages send this policy instead (the middleware keeps
a policy a response already has): same-origin files only, no inline script or style, no framing, forms
posting only back to the dashboard."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Any

from fastapi import Request
from fastapi.responses import HTMLResponse
from fastapi.templating import Jinja2Templates

from api.deps import Principal

PAGE_CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; connect-src 'self'; "
            "form-action 'self'; base-uri 'none'; frame-ancestors 'none'")
TEMPLATES = Jinja2Templates(directory=str(Path(__file__).parent / "templates"))


def _when(value: datetime | str | None) -> str:
    if value is None:
        return "—"
    if isinstance(value, str):
        value = datetime.fromisoformat(value)
    return value.strftime("%Y-%m-%d %H:%M:%S")


def _seconds(value: float | None) -> str:
    if value is None:
        return "—"
    return f"{value:.1f} s" if value < 120 else f"{value / 60:.1f} min"


def _size(value: int | None) -> str:
    if value is None:
        return "—"
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return str(value)


def _metres(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f}"


TEMPLATES.env.filters.update(when=_when, seconds=_seconds, size=_size, metres=_metres)


def page(request: Request, name: str, viewer: Principal | None, status: int = 200,
         headers: dict[str, str] | None = None, **context: Any) -> HTMLResponse:
    response = TEMPLATES.TemplateResponse(request, name, {"viewer": viewer, **context}, status_code=status)
    response.headers["Content-Security-Policy"] = PAGE_CSP
    # Same-origin requests from a page carry its Origin (the login form's check needs it; under
    # no-referrer a browser without fetch metadata would send "null"); other sites still get nothing.
    response.headers["Referrer-Policy"] = "same-origin"
    # Pages show live state and what one key may see: never from a shared cache.
    response.headers["Cache-Control"] = "no-store"
    for k, v in (headers or {}).items():
        response.headers[k] = v
    return response
