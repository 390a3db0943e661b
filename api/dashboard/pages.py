"""Dashboard pages: areas, one area (logs, jobs, bundles and their channel history), one job (live
per-stage progress), one bundle's report (plots and tables). Read-only: every change still goes
through the API. Out of the OpenAPI document: tests/dashboard covers their auth instead."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response

import api.dashboard.report_view as report_view
import api.dashboard.views as views
from api.dashboard.auth import JsonViewerDep, PageError, ViewerDep, visible_area, visible_bundle, visible_job
from api.dashboard.templating import page
from api.deps import SessionDep
from api.services.jobs import job_public
from storage import repositories as repo
from storage import scoped
from workers.stage_registry import STAGES

router = APIRouter(prefix="/dashboard", include_in_schema=False)
# Bundles never change, but what a key may see can: a browser may keep a plot, no shared cache may.
PLOT_CACHE = "private, max-age=3600"


@router.get("", name="dashboard_home")
def areas(request: Request, session: SessionDep, viewer: ViewerDep) -> Response:
    return page(request, "areas.html", viewer, areas=views.areas_overview(session, viewer))


@router.get("/areas/{area}", name="dashboard_area")
def area(area: str, request: Request, session: SessionDep, viewer: ViewerDep) -> Response:
    row = visible_area(session, viewer, area)
    return page(request, "area.html", viewer, **views.area_detail(session, row))


@router.get("/jobs/{job_id}", name="dashboard_job")
def job(job_id: str, request: Request, session: SessionDep, viewer: ViewerDep) -> Response:
    row, area_row = visible_job(session, viewer, job_id)
    found = scoped.bundle(session, viewer.scope, row.bundle_id) if row.bundle_id else None
    bundle = found[0] if found else None
    return page(request, "job.html", viewer, job=job_public(row, area_row.name), bundle=bundle,
                terminal=row.state in views.TERMINAL, stage_summaries={st.name: st.summary for st in STAGES})


@router.get("/jobs/{job_id}/progress", name="dashboard_job_progress")
def job_progress(job_id: str, session: SessionDep, viewer: JsonViewerDep) -> JSONResponse:
    """What the job page's script polls: the API's job document, authorised by the session cookie."""
    row, area_row = visible_job(session, viewer, job_id)
    return JSONResponse(job_public(row, area_row.name).model_dump(mode="json"), headers={"Cache-Control": "no-store"})


@router.get("/bundles/{bundle_id}/report", name="dashboard_report")
def report(bundle_id: str, request: Request, session: SessionDep, viewer: ViewerDep) -> Response:
    bundle, area_row = visible_bundle(session, viewer, bundle_id)
    stable = repo.stable_bundle(session, area_row.id)
    event = repo.promotion_of(session, bundle.id)
    return page(request, "report.html", viewer, bundle=bundle, area=area_row, event=event,
                channel="stable" if stable is not None and stable.id == bundle.id else "candidate",
                **report_view.page_context(bundle))


@router.get("/bundles/{bundle_id}/plots/horizons.svg", name="dashboard_horizon_plot")
def horizon_plot(bundle_id: str, session: SessionDep, viewer: ViewerDep) -> Response:
    bundle, _ = visible_bundle(session, viewer, bundle_id)
    return Response(report_view.horizon_plot(bundle.report_key), media_type="image/svg+xml",
                    headers={"Cache-Control": PLOT_CACHE})


@router.get("/bundles/{bundle_id}/plots/samples/{index}.png", name="dashboard_sample_plot")
def sample_plot(bundle_id: str, index: int, session: SessionDep, viewer: ViewerDep) -> Response:
    bundle, _ = visible_bundle(session, viewer, bundle_id)
    png = report_view.sample_plot(bundle.report_key, index)
    if png is None:
        raise PageError(404, "Not found", f"bundle {bundle_id!r} has no sample {index}")
    return Response(png, media_type="image/png", headers={"Cache-Control": PLOT_CACHE})
