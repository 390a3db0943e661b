"""The dashboard in headless Chromium (Debian's package, driven by Playwright), against a real
`fleetcast serve` with its own home: log in with the admin key, follow a job to success on the live
progress bars, open its report, check that the plots and tables are there, take screenshots.

Screenshots go to the test's temporary directory; with FLEETCAST_DASHBOARD_SCREENSHOTS set to a
directory they are copied there too (`make screenshots` writes docs/images)."""

from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import expect

from tests.dashboard.world import make_area, start_job, upload_logs
from tests.e2e.conftest import _embedded
from tests.support import wait_for

CHROMIUM = Path(os.environ.get("FLEETCAST_CHROMIUM", "/usr/bin/chromium"))
AREA = "browser"
JOB_TIMEOUT_MS = 300_000


@pytest.fixture
def chromium():
    if not CHROMIUM.exists():
        pytest.skip(f"no Chromium at {CHROMIUM}: install Debian's package (apt-get install chromium; `make test` "
                    "does where it can) or point FLEETCAST_CHROMIUM at one")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        # Chromium's sandbox cannot start as root (CI runs as root); the pages are our own.
        args = ["--no-sandbox"] if os.geteuid() == 0 else []
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=args)
        try:
            yield browser
        finally:
            browser.close()


@pytest.mark.slow
def test_log_in_follow_a_job_to_success_and_read_its_report(chromium, tmp_path):
    with contextmanager(_embedded)(tmp_path) as service, httpx.Client(base_url=service.url, timeout=60) as http:
        make_area(http, service.key, AREA, tmp_path)
        valid, _ = upload_logs(http, service.key, AREA, tmp_path)
        job_id = start_job(http, service.key, AREA, valid)

        page = chromium.new_page(viewport={"width": 1280, "height": 900})
        problems: list[str] = []  # console errors include every CSP violation
        page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: problems.append(str(e)))
        polls: list[str] = []
        page.on("request", lambda r: polls.append(r.url) if r.url.endswith("/progress") else None)

        page.goto(f"{service.url}/dashboard/jobs/{job_id}")
        assert "/dashboard/login" in page.url
        page.fill("#key", service.key)
        page.click("button[type=submit]")
        page.wait_for_url(f"**/dashboard/jobs/{job_id}")
        assert "fleetcast_dashboard" not in page.evaluate("document.cookie"), "the session cookie is HttpOnly"
        first_state = page.get_attribute("#job", "data-state")

        # Playwright's locator assertions, not wait_for_function: the page's CSP forbids the eval that needs.
        expect(page.locator("#job-state")).to_have_text("succeeded", timeout=JOB_TIMEOUT_MS)
        expect(page.locator("#job-bundle a")).to_be_visible()  # the reload after success shows the bundle
        bars = page.eval_on_selector_all("tr[data-stage] progress", "els => els.map(e => e.value)")
        assert len(bars) == 7 and all(v == 1.0 for v in bars)
        if first_state not in ("succeeded", "failed", "cancelled"):
            assert polls, "the page followed the running job by polling, not by being reloaded by hand"
        job_png = tmp_path / "dashboard-job.png"
        page.screenshot(path=str(job_png), full_page=True)

        page.click("#job-bundle a")
        page.wait_for_url("**/report")
        wait_for(lambda: page.evaluate("[...document.images].every(i => i.complete)"), 60, "the report's images")
        sizes = page.eval_on_selector_all("img", "els => els.map(e => [e.id, e.naturalWidth])")
        assert ["horizon-plot", 864] in sizes, sizes  # decoded, at the SVG's own width: 9 in = 648 pt
        samples = page.eval_on_selector_all("figure.sample img", "els => els.map(e => e.naturalWidth)")
        assert samples and all(w == 400 for w in samples)
        # Table II by behaviour, and its multi-modal companion (Argoverse 2's figures per behaviour).
        assert page.locator("caption", has_text="Table II — per behaviour").count() == 1
        assert page.locator("caption", has_text="Table II, multi-modal").count() == 1
        assert page.locator("table.behaviour tbody tr").count() >= 2
        report_png = tmp_path / "dashboard-report.png"
        page.screenshot(path=str(report_png), full_page=True)

        page.click(f"nav.crumbs a[href='/dashboard/areas/{AREA}']")
        page.wait_for_url(f"**/dashboard/areas/{AREA}")
        expect(page.locator("tr.rejected td.reason")).not_to_be_empty()
        expect(page.locator("text=auto_promoted").first).to_be_visible()
        area_png = tmp_path / "dashboard-area.png"
        page.screenshot(path=str(area_png), full_page=True)
        assert not problems, problems

    target = os.environ.get("FLEETCAST_DASHBOARD_SCREENSHOTS")
    if target:
        Path(target).mkdir(parents=True, exist_ok=True)
        for png in (job_png, report_png):  # the area page shows a hostile file name: not for the docs
            shutil.copy(png, Path(target) / png.name)
