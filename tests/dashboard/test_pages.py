"""What the pages show, for a finished job on an area with a map: logs with their status and rejection
reason, the job's stages, bundles with channel and promotion history, and the report's plots, Table II
and sample predictions (served as images the browser can decode)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import cv2
import numpy as np
import pytest
from markupsafe import escape

from tests.api.conftest import auth
from tests.dashboard.conftest import AREA, browser_for, login
from workers.stage_registry import stage as declared_stage


@pytest.fixture(scope="module")
def admin(dash_app, world):
    client = browser_for(dash_app.app, "10.78.0.1")
    assert login(client, world.keys["admin"]).status_code == 303
    return client


def _report(dash_app, world) -> dict:
    return dash_app.get(f"/v1/bundles/{world.job['bundle_id']}/report", headers=auth(world.keys["admin"])).json()


def test_pages_carry_their_own_csp_and_are_never_cached(admin, world):
    r = admin.get(f"/dashboard/areas/{AREA}")
    csp = r.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "frame-ancestors 'none'" in csp and "unsafe-inline" not in csp
    assert r.headers["cache-control"] == "no-store" and r.headers["x-frame-options"] == "DENY"
    assert "<script>" not in r.text and " style=" not in r.text  # nothing the CSP would block
    js = admin.get("/dashboard/static/job.js")
    assert js.status_code == 200 and "javascript" in js.headers["content-type"]


def test_the_area_page_lists_logs_with_reasons_jobs_and_bundles_with_their_history(admin, dash_app, world):
    page = admin.get(f"/dashboard/areas/{AREA}").text
    log = dash_app.get(f"/v1/areas/{AREA}/logs/{world.rejected_log}", headers=auth(world.keys["admin"])).json()
    assert log["reason"] and str(escape(log["reason"])) in page
    assert "demo_0.mcap" in page and "<img src=x" not in page
    assert "&lt;img src=x onerror=&#34;alert(1)&#34;&gt;broken.mcap" in page
    assert f"/dashboard/jobs/{world.job['id']}" in page
    assert f"/dashboard/bundles/{world.job['bundle_id']}/report" in page
    history = dash_app.get(f"/v1/areas/{AREA}/bundles/channels", headers=auth(world.keys["admin"])).json()
    assert [e["action"] for e in history] == ["published", "auto_promoted"]
    assert "auto_promoted" in page and "the first bundle of the area" in page and 'class="badge stable"' in page


def test_the_job_page_has_a_progress_bar_per_stage_and_its_poll_document(admin, world):
    job = world.job
    page = admin.get(f"/dashboard/jobs/{job['id']}").text
    for stage in job["stages"]:
        assert f'data-stage="{stage["name"]}"' in page
        assert str(escape(declared_stage(stage["name"]).summary)) in page  # what it does, from the registry
    assert page.count("<progress") == len(job["stages"]) + 1  # one per stage and the job's
    assert 'data-progress-url="/dashboard/jobs/' in page and "/dashboard/static/job.js" in page
    polled = admin.get(f"/dashboard/jobs/{job['id']}/progress").json()
    assert polled["state"] == "succeeded" and [s["progress"] for s in polled["stages"]] == [1.0] * len(job["stages"])


def test_the_report_page_shows_the_plot_table_two_and_the_samples(admin, dash_app, world):
    bundle = world.job["bundle_id"]
    report = _report(dash_app, world)
    page = admin.get(f"/dashboard/bundles/{bundle}/report").text
    assert f'src="/dashboard/bundles/{bundle}/plots/horizons.svg"' in page
    behaviours = next(iter(report["metrics"]["kalman"]["by_behaviour"]))
    assert "Per behaviour (Table II)" in page and f"{behaviours} ADE/FDE (N)" in page
    assert report["samples"]["windows"] > 0 and report["samples"]["missing"] == []
    for i in range(report["samples"]["windows"]):
        assert f"/dashboard/bundles/{bundle}/plots/samples/{i}.png" in page


def test_the_horizon_plot_is_an_svg_with_a_line_per_trajectory_model(admin, dash_app, world):
    r = admin.get(f"/dashboard/bundles/{world.job['bundle_id']}/plots/horizons.svg")
    assert r.headers["content-type"] == "image/svg+xml" and r.headers["cache-control"].startswith("private")
    texts = {"".join(t.itertext()).strip() for t in ET.fromstring(r.content).iter("{http://www.w3.org/2000/svg}text")}
    trajectory_models = {n for n, res in _report(dash_app, world)["metrics"].items() if "overall" in res}
    assert trajectory_models and trajectory_models <= texts
    again = admin.get(f"/dashboard/bundles/{world.job['bundle_id']}/plots/horizons.svg")
    assert again.content == r.content


def test_sample_images_decode_and_show_the_raster_under_the_drawing(admin, dash_app, world):
    bundle = world.job["bundle_id"]
    for i in range(_report(dash_app, world)["samples"]["windows"]):
        r = admin.get(f"/dashboard/bundles/{bundle}/plots/samples/{i}.png")
        assert r.status_code == 200 and r.headers["content-type"] == "image/png"
        image = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR)
        assert image.shape == (400, 400, 3)
        # The map's lanes are drawn in colour (hue = lane heading): a plain background would be grey.
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        assert (hsv[..., 1] > 80).mean() > 0.01
    assert admin.get(f"/dashboard/bundles/{bundle}/plots/samples/99.png").status_code == 404


def test_the_report_names_its_samples_and_they_sit_beside_it(dash_app, world):

    from storage import artifact_keys
    from storage import repositories as repo
    from storage.blobs import get_blob_store
    from storage.db import session_scope

    with session_scope() as s:
        report_key = repo.bundle_by_id(s, world.job["bundle_id"]).report_key
    doc = json.loads(get_blob_store().get_bytes(artifact_keys.bundle_samples(report_key)))
    assert doc["format"] == "fleetcast-samples/1"
    assert len(doc["samples"]) == _report(dash_app, world)["samples"]["windows"]
    assert all(s["raster_png"] and s["generated"] and "kalman" in s["predictions"] for s in doc["samples"])
