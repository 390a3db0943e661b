"""The load benchmark's (bench/load.py) set-up and checks: an area with two valid logs and a finished
job to poll before the load, and afterwards every upload present, whole, and where it should be."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import httpx
import load_service

AREA = "load"
GEOFENCE = [[-118.37, 34.13], [-118.35, 34.13], [-118.35, 34.15], [-118.37, 34.15]]


# Set-up: an area, two small valid logs, a finished job to poll.

def _seed_log(path: Path, road_test_id: str) -> Path:
    from core.logs.contract import DriveLog, LogMetadata, Obstacle, ObstacleType, PerceptionFrame
    from core.logs.writer import write_log

    frames = [PerceptionFrame(1_700_000_000_000_000_000 + k * 100_000_000,
                              [Obstacle(f"car-{i}", ObstacleType.VEHICLE, 2.0 * i + (3.0 + i) * k * 0.1, 3.5 * i,
                                        0.0, 3.0 + i, 0.0, 4.5, 1.8) for i in range(4)])
              for k in range(120)]
    write_log(path, DriveLog(frames, LogMetadata(road_test_id=road_test_id, vehicle_id="v1", area=AREA)))
    return path


def _ok(r: httpx.Response, *codes: int) -> dict | list:
    if r.status_code not in codes:
        raise RuntimeError(f"{r.request.method} {r.request.url.path} → {r.status_code}: {r.text[:500]}")
    return r.json()


def _wait(check, timeout_s: float, what: str):  # noqa: ANN001, ANN202
    deadline = time.monotonic() + timeout_s
    while not (value := check()):
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.3)
    return value


def prepare(client: httpx.Client, tmp: Path) -> dict:
    area = _ok(client.post("/v1/areas", json={"name": AREA, "geofence": GEOFENCE, "origin_lat": 34.14,
                                              "origin_lon": -118.36}), 201)
    ids = []
    for name in ("seed-a", "seed-b"):
        path = _seed_log(tmp / f"{name}.mcap", name)
        ids.append(_ok(client.post(f"/v1/areas/{AREA}/logs", content=path.read_bytes(),
                                   params={"filename": path.name}), 201)["id"])

    def validated() -> list[dict] | None:
        rows = [_ok(client.get(f"/v1/areas/{AREA}/logs/{i}"), 200) for i in ids]
        return rows if all(r["status"] in ("valid", "rejected") for r in rows) else None

    rows = _wait(validated, 120, "the seed logs to be validated")
    if any(r["status"] != "valid" for r in rows):
        raise RuntimeError(f"a seed log was rejected: {[r['reason'] for r in rows]}")
    job = _ok(client.post(f"/v1/areas/{AREA}/jobs", json={"stages": ["validate"]}), 202)

    def finished() -> dict | None:
        row = _ok(client.get(f"/v1/jobs/{job['id']}"), 200)
        return row if row["state"] in ("succeeded", "failed", "cancelled") else None

    job = _wait(finished, 180, "the validate job to finish")
    return {"area_id": area["id"], "job_id": job["id"], "job_state": job["state"], "seed_log_ids": ids}


# Afterwards: every upload present, whole, and where it should be.

def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(4 * 1024 * 1024):
            digest.update(block)
    return digest.hexdigest()


def verify(client: httpx.Client, service: load_service.Service, area_id: str, records: list[dict]) -> dict:
    listed = {row["sha256"]: row for row in _ok(client.get(f"/v1/areas/{AREA}/logs"), 200)}
    problems: list[str] = []
    verified = 0
    for rec in records:
        found = _upload_problems(rec, listed.get(rec["sha256"]), service.storage_dir / "logs" / area_id)
        problems += [f"seed {rec['seed']}: {p}" for p in found]
        verified += not found
    spool = service.home / "spool" / "uploads"
    leftovers = sorted(p.name for p in spool.iterdir()) if spool.is_dir() else []
    if leftovers:
        problems.append(f"spool files left behind: {leftovers}")
    if len({r["sha256"] for r in records}) != len(records):
        problems.append("two uploads had the same body")
    statuses: dict[str, int] = {}
    for rec in records:
        if (row := listed.get(rec["sha256"])) is not None:
            statuses[row["status"]] = statuses.get(row["status"], 0) + 1
    return {"uploads": len(records), "verified": verified, "problems": problems, "ok": not problems,
            "log_statuses": statuses}


def _upload_problems(rec: dict, row: dict | None, blob_dir: Path) -> list[str]:
    """What is wrong with one upload: its answer, its listed log, its stored blob (by the client's sha256)."""
    sha = rec["sha256"]
    if rec["status"] != 201:
        return [f"upload answered {rec['status']}: {str(rec['body'])[:200]}"]
    found = []
    if rec["body"].get("sha256") != sha:
        found.append(f"the API answered sha256 {rec['body'].get('sha256')}, the client sent {sha}")
    if row is None:
        found.append(f"no log with sha256 {sha} in GET /v1/areas/{AREA}/logs")
    elif row["size_bytes"] != rec["bytes"] or row["id"] != rec["body"].get("id"):
        found.append(f"listed log {row['id']} has {row['size_bytes']} bytes, the client sent {rec['bytes']}")
    blob = blob_dir / f"{sha}.mcap"
    if not blob.is_file():
        found.append(f"no stored blob at {blob}")
    elif (on_disk := _file_sha256(blob)) != sha:
        found.append(f"the stored blob's sha256 is {on_disk}, the client sent {sha}")
    return found
