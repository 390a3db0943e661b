"""`GET /metrics`: admin only; request latency per route template; jobs, outcomes and stage durations
from the database (whichever process wrote them); queue depths from the real broker."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from prometheus_client.parser import text_string_to_metric_families

from tests.api.conftest import GEOFENCE, auth


def _samples(client, key) -> dict[tuple[str, tuple], float]:
    r = client.get("/metrics", headers=auth(key))
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/plain")
    out = {}
    for family in text_string_to_metric_families(r.text):
        for s in family.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return out


def test_metrics_need_an_admin_key(app_client, keys):
    assert app_client.get("/metrics").status_code == 401
    assert app_client.get("/metrics", headers=auth(keys["uploader"])).status_code == 403
    assert app_client.get("/metrics", headers=auth(keys["vehicle"])).status_code == 403


def test_request_latency_is_labelled_by_route_template(app_client, keys, areas):
    before = _samples(app_client, keys["admin"])
    for job_id in ("a" * 32, "b" * 32, "c" * 32):
        assert app_client.get(f"/v1/jobs/{job_id}", headers=auth(keys["admin"])).status_code == 404
    assert app_client.get("/no/such/path").status_code == 404
    after = _samples(app_client, keys["admin"])
    key = ("fleetcast_http_request_duration_seconds_count",
           (("method", "GET"), ("route", "/v1/jobs/{job_id}"), ("status", "404")))
    assert after[key] - before.get(key, 0.0) == 3
    unmatched = ("fleetcast_http_request_duration_seconds_count",
                 (("method", "GET"), ("route", "unmatched"), ("status", "404")))
    assert after[unmatched] - before.get(unmatched, 0.0) == 1
    assert not any("aaaa" in str(labels) for _, labels in after)  # no series per id


def test_jobs_outcomes_and_stage_durations_come_from_the_database(app_client, keys, areas):
    from storage import repositories as repo
    from storage.db import session_scope
    from storage.models import Job, JobStage

    # An area of its own: the planted job must not show up in other tests' listings.
    r = app_client.post("/v1/areas", headers=auth(keys["admin"]), json={
        "name": "metrics-only", "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36})
    assert r.status_code == 201, r.text
    before = _samples(app_client, keys["admin"])
    start = datetime.now(UTC).replace(tzinfo=None) - timedelta(minutes=5)
    with session_scope() as s:
        area = repo.area_by_name(s, "metrics-only")
        job = Job(area_id=area.id, state="failed", spec={}, reason="planted by the metrics test")
        s.add(job)
        s.flush()
        s.add(JobStage(job_id=job.id, name="train", position=0, state="succeeded", started_at=start,
                       finished_at=start + timedelta(seconds=42)))
    after = _samples(app_client, keys["admin"])

    def delta(name, **labels):
        k = (name, tuple(sorted(labels.items())))
        return after.get(k, 0.0) - before.get(k, 0.0)

    assert delta("fleetcast_jobs", state="failed") == 1
    assert delta("fleetcast_job_outcomes_total", outcome="failed") == 1
    assert delta("fleetcast_stage_duration_seconds_count", stage="train") == 1
    assert abs(delta("fleetcast_stage_duration_seconds_sum", stage="train") - 42.0) < 1e-6
    assert delta("fleetcast_stage_duration_seconds_bucket", stage="train", le="30.0") == 0
    assert delta("fleetcast_stage_duration_seconds_bucket", stage="train", le="60.0") == 1


def test_queue_depths_come_from_the_broker(app_client, keys):
    samples = _samples(app_client, keys["admin"])
    assert samples[("fleetcast_broker_up", ())] == 1
    for queue in ("cpu", "gpu"):
        assert samples[("fleetcast_queue_messages", (("queue", queue),))] >= 0
