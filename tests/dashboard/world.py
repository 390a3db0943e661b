"""A small demo area built over HTTP, for the dashboard tests: the demo map, a few simulated logs and
one log that is rejected, then a fast job (the analytic baselines, a short cost tuning). Works with
FastAPI's TestClient and with an httpx client against a running service alike."""

from __future__ import annotations

from pathlib import Path

import httpx

from api.cli.demo import DEMO_GEOFENCE, DEMO_ORIGIN
from core.models.registry import BASELINES
from core.sim import generate_demo_area
from tests.api.conftest import auth, upload_map, wait_job, wait_log

# Kalman has covariances: the report's samples show its ellipses. The cost tuning is cut short: what
# the dashboard shows is under test here, not the tuner.
FAST_JOB = {"models": list(BASELINES), "config": {"autotune": {"max_datums": 300, "steps": 100}}}
NOT_A_LOG = b"this is not an MCAP file"
# An uploader names its files: the pages must show this as text, never as markup.
HOSTILE_NAME = '<img src=x onerror="alert(1)">broken.mcap'


def make_area(client: httpx.Client, admin_key: str, name: str, tmp: Path, with_map: bool = True) -> None:
    r = client.post("/v1/areas", headers=auth(admin_key), json={
        "name": name, "description": "Synthetic 4-way junction", "geofence": DEMO_GEOFENCE,
        "origin_lat": DEMO_ORIGIN[0], "origin_lon": DEMO_ORIGIN[1]})
    assert r.status_code == 201, r.text
    if with_map:
        generated = generate_demo_area(tmp / name, n_logs=0)
        assert upload_map(client, admin_key, name, generated["map"].read_bytes())["status"] == "valid"


def upload_logs(client: httpx.Client, key: str, area: str, tmp: Path, n_logs: int = 2,
                duration_s: float = 20.0) -> tuple[list[str], str]:
    """(ids of the valid logs, id of the rejected one), once every log is decided."""
    generated = generate_demo_area(tmp / f"{area}-logs", n_logs=n_logs, duration_s=duration_s)
    valid = []
    for path in generated["logs"]:
        r = client.post(f"/v1/areas/{area}/logs", headers=auth(key), params={"filename": path.name},
                        content=path.read_bytes())
        assert r.status_code == 201, r.text
        valid.append(r.json()["id"])
    r = client.post(f"/v1/areas/{area}/logs", headers=auth(key), params={"filename": HOSTILE_NAME},
                    content=NOT_A_LOG)
    assert r.status_code == 201, r.text
    rejected = r.json()["id"]
    for log_id in valid:
        assert wait_log(client, key, area, log_id)["status"] == "valid"
    assert wait_log(client, key, area, rejected)["status"] == "rejected"
    return valid, rejected


def start_job(client: httpx.Client, key: str, area: str, log_ids: list[str]) -> str:
    r = client.post(f"/v1/areas/{area}/jobs", headers=auth(key), json={"log_ids": log_ids, **FAST_JOB})
    assert r.status_code == 202, r.text
    return r.json()["id"]


def finished_job(client: httpx.Client, key: str, job_id: str) -> dict:
    job = wait_job(client, key, job_id, timeout_s=300)
    assert job["state"] == "succeeded", job
    return job
