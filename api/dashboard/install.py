"""The operator dashboard, served by the API under /dashboard: server-rendered pages for admin and
uploader keys, with the API's auth (docs/api.md, "Dashboard")."""

from __future__ import annotations

from pathlib import Path
from urllib.parse import quote

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles

from api.dashboard.auth import LoginRequired, PageError
from api.dashboard.login import router as login_router
from api.dashboard.pages import router as pages_router
from api.dashboard.templating import page

STATIC = Path(__file__).parent / "static"


def install_dashboard(app: FastAPI) -> None:
    app.include_router(login_router)
    app.include_router(pages_router)
    # The stylesheet and the script only: nothing in them is secret, so they need no session.
    app.mount("/dashboard/static", StaticFiles(directory=STATIC), name="dashboard_static")

    @app.exception_handler(LoginRequired)
    async def _login(_req: Request, exc: LoginRequired) -> Response:
        if exc.json:
            return JSONResponse({"error": "unauthorized", "message": "log in to the dashboard first", "where": {}},
                                status_code=401)
        return RedirectResponse(f"/dashboard/login?next={quote(exc.next_path)}", status_code=303)

    @app.exception_handler(PageError)
    async def _page_error(req: Request, exc: PageError) -> Response:
        return page(req, "error.html", None, status=exc.status, headers=exc.headers, title=exc.title,
                    message=exc.message)
