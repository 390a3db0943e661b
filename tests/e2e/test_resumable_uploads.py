"""Resumable uploads against the running service, on the embedded default and on production (Postgres,
Redis, moto's S3 server): tus through the API on both, parts straight to the bucket on S3. Interrupted
parts are sent again, the file becomes one log with its declared sha256, and deduplication holds across
the single-request, tus and direct paths."""

from __future__ import annotations

import base64
import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from api.cli.client import ClientError, FleetcastClient
from api.cli.resumable_client import TUS, ResumableUploader, file_sha256
from tests.support import straight_line_log, wait_for

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))  # the bench's flaky link, shared
from ingest import Dropping  # noqa: E402

GEOFENCE = [[-118.365, 34.135], [-118.355, 34.135], [-118.355, 34.145], [-118.365, 34.145]]


def _client(service) -> FleetcastClient:  # noqa: ANN001 - the e2e Service
    c = FleetcastClient(service.url, service.key)
    c.post("/v1/areas", {"name": "up", "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36})
    return c


def _metadata(**items: str) -> str:
    return ",".join(f"{k} {base64.b64encode(v.encode()).decode()}" for k, v in items.items())


def _interrupted_patch(c: FleetcastClient, location: str, data: bytes, offset: int, n: int) -> None:
    """A part whose connection drops half-way: the service keeps none of it."""
    def body():
        yield data[offset: offset + n // 2]
        raise ConnectionResetError("link dropped")

    with pytest.raises((httpx.HTTPError, ConnectionResetError)):
        c.http.patch(location, content=body(), headers={**TUS, "Upload-Offset": str(offset), "Content-Length": str(n),
                                                         "Content-Type": "application/offset+octet-stream"})


def _offset(c: FleetcastClient, location: str) -> int:
    return int(c._check(c.http.head(location, headers=TUS), ok=(200,)).headers["Upload-Offset"])


def test_an_interrupted_tus_upload_resumes_from_the_service_offset_and_becomes_one_log(service, tmp_path):
    c = _client(service)
    path = straight_line_log(tmp_path / "drive.mcap", seconds=120.0)
    data, sha = path.read_bytes(), file_sha256(path)
    part = 8 * 1024
    created = c._check(c.http.post("/v1/areas/up/uploads", headers={
        **TUS, "Upload-Length": str(len(data)), "Upload-Metadata": _metadata(filename="drive.mcap", sha256=sha)}),
        ok=(201,))
    location = created.headers["Location"]
    first = c._check(c.http.patch(location, content=data[:part], headers={
        **TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"}), ok=(204,))
    assert first.headers["Upload-Offset"] == str(part)
    _interrupted_patch(c, location, data, part, part)
    assert wait_for(lambda: _offset(c, location) == part, 10, "the offset after the dropped part")

    # A wrong offset is refused with the right one, and nothing is stored.
    wrong = c.http.patch(location, content=b"x" * 10, headers={
        **TUS, "Upload-Offset": "3", "Content-Type": "application/offset+octet-stream"})
    assert wrong.status_code == 409 and wrong.headers["Upload-Offset"] == str(part)

    # A new run knows nothing but the file: the service hands it the unfinished session.
    out = ResumableUploader(c, part_bytes=part).tus("up", path, sha)
    assert out.resumed_from == part
    assert out.parts_sent == -(-(len(data) - part) // part)  # each remaining part once
    log = c.get(f"/v1/areas/up/logs/{out.log_id}")
    assert log["sha256"] == sha == hashlib.sha256(data).hexdigest() and log["size_bytes"] == len(data)
    assert wait_for(lambda: c.get(f"/v1/areas/up/logs/{out.log_id}")["status"] == "valid", 60, "validation")
    assert len(c.get("/v1/areas/up/logs")) == 1

    # The same file again, by any path, is the same log.
    again = ResumableUploader(c, part_bytes=part).tus("up", path, sha)
    assert again.log_id == out.log_id and again.parts_sent == 0
    single = c.upload_log("up", path)
    assert single["id"] == out.log_id
    assert len(c.get("/v1/areas/up/logs")) == 1


def test_a_file_that_is_not_the_declared_one_is_refused_and_leaves_no_log(service, tmp_path):
    c = _client(service)
    path = straight_line_log(tmp_path / "drive.mcap", seconds=30.0)
    wrong_sha = "0" * 64
    with pytest.raises(ClientError, match="sha256"):
        ResumableUploader(c, part_bytes=16 * 1024).tus("up", path, wrong_sha)
    assert c.get("/v1/areas/up/logs") == []
    leftovers = [p for p in (service.home / "storage" / "uploads").rglob("*") if p.is_file()] \
        if (service.home / "storage" / "uploads").exists() else []
    assert leftovers == []


def test_tus_requests_are_bounded_before_anything_is_stored(service, tmp_path):
    c = _client(service)
    h = {**TUS, "Upload-Metadata": _metadata(sha256="a" * 64)}
    too_big = c.http.post("/v1/areas/up/uploads", headers={**h, "Upload-Length": str(10**13)})
    assert too_big.status_code == 413
    no_sha = c.http.post("/v1/areas/up/uploads", headers={**TUS, "Upload-Length": "100"})
    assert no_sha.status_code == 400 and "sha256" in no_sha.json()["message"]
    old = c.http.post("/v1/areas/up/uploads", headers={**h, "Tus-Resumable": "0.2.2", "Upload-Length": "100"})
    assert old.status_code == 412
    created = c._check(c.http.post("/v1/areas/up/uploads", headers={**h, "Upload-Length": "100"}), ok=(201,))
    over = c.http.patch(created.headers["Location"], content=b"x" * 200, headers={
        **TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"})
    assert over.status_code == 413
    assert _offset(c, created.headers["Location"]) == 0
    stranger = httpx.head(f"{service.url}{created.headers['Location']}", headers=TUS)
    assert stranger.status_code == 401


def test_direct_to_bucket_parts_resume_and_are_verified_by_a_worker(service, tmp_path):
    c = _client(service)
    path = tmp_path / "big.bin"
    path.write_bytes(os.urandom(11 * 1024 * 1024))  # 3 parts of 5 MiB; not a log: validation rejects it
    sha = file_sha256(path)
    if service.env.get("FLEETCAST_STORAGE_BACKEND") != "s3":
        with pytest.raises(ClientError, match="S3 storage backend"):
            ResumableUploader(c).direct("up", path, sha)
        return
    up = c.post("/v1/areas/up/uploads/direct", {"size_bytes": path.stat().st_size, "sha256": sha,
                                                "filename": "big.bin"})
    assert up["part_count"] == 3
    urls = c.get(f"/v1/areas/up/uploads/{up['id']}/parts", params={"first": 1, "count": 3})["urls"]
    data = path.read_bytes()
    assert httpx.put(urls["1"], content=data[: up["part_bytes"]]).status_code == 200  # then the link drops
    incomplete = c.http.post(f"/v1/areas/up/uploads/{up['id']}/complete")
    assert incomplete.status_code == 409 and "parts" in incomplete.json()["message"]

    out = ResumableUploader(c).direct("up", path, sha)
    assert out.upload_id == up["id"] and out.resumed_from == up["part_bytes"] and out.parts_sent == 2
    log = c.get(f"/v1/areas/up/logs/{out.log_id}")
    assert log["sha256"] == sha and log["size_bytes"] == len(data)
    final = wait_for(lambda: (r := c.get(f"/v1/areas/up/logs/{out.log_id}"))["status"] in ("valid", "rejected")
                     and r, 60, "validation")
    assert final["status"] == "rejected"  # random bytes are no MCAP log, and the reason says so
    # The staging object is gone once the log is stored by content.
    import boto3

    s3 = boto3.client("s3", endpoint_url=service.env["FLEETCAST_S3_ENDPOINT_URL"], region_name="us-east-1",
                      aws_access_key_id="testing", aws_secret_access_key="testing")
    keys = [o["Key"] for o in s3.list_objects_v2(Bucket=service.env["FLEETCAST_S3_BUCKET"]).get("Contents", [])]
    assert not [k for k in keys if k.startswith("uploads/")]
    assert any(k.endswith(f"{sha}.mcap") for k in keys)
    # Deduplication across paths: the tus path and a second direct upload find the same log.
    assert ResumableUploader(c, part_bytes=4 * 1024 * 1024).tus("up", path, sha).log_id == out.log_id
    assert ResumableUploader(c).direct("up", path, sha).log_id == out.log_id
    time.sleep(0)
    assert len(c.get("/v1/areas/up/logs")) == 1



def test_dropped_links_are_retried_with_backoff_and_each_costs_at_most_one_part(service, tmp_path):
    c = _client(service)
    path = tmp_path / "long.bin"
    path.write_bytes(os.urandom(6 * 256 * 1024 + 1234))  # 7 parts of 256 KiB (the last one short)
    sha = file_sha256(path)
    transport = Dropping({2, 4, 5}, after=64 * 1024)  # three interruptions, two of them back to back
    c.http = httpx.Client(base_url=service.url, headers=c.http.headers, transport=transport, timeout=30)
    notes: list[str] = []
    out = ResumableUploader(c, part_bytes=256 * 1024, max_wait_s=0.5, on_retry=notes.append).tus("up", path, sha)
    assert out.retries == 3 and len(notes) == 3 and all("retrying" in n for n in notes)
    assert transport.patches == 7 + 3  # each interruption re-sent one part, no more
    log = c.get(f"/v1/areas/up/logs/{out.log_id}")
    assert log["sha256"] == sha and log["size_bytes"] == path.stat().st_size
    assert len(c.get("/v1/areas/up/logs")) == 1


def test_the_cli_resumes_an_upload_it_did_not_start_and_reports_it(service, tmp_path):
    c = _client(service)
    path = straight_line_log(tmp_path / "drive.mcap", seconds=120.0)
    data, sha = path.read_bytes(), file_sha256(path)
    created = c._check(c.http.post("/v1/areas/up/uploads", headers={
        **TUS, "Upload-Length": str(len(data)), "Upload-Metadata": _metadata(filename="drive.mcap", sha256=sha)}),
        ok=(201,))
    c._check(c.http.patch(created.headers["Location"], content=data[:10_000], headers={
        **TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"}), ok=(204,))
    env = {**service.env, "FLEETCAST_URL": service.url, "FLEETCAST_API_KEY": service.key, "COLUMNS": "200"}
    cli = [sys.executable, "-m", "api.cli.main", "upload", "up"]
    done = subprocess.run([*cli, str(path), "--via", "tus", "--part-mib", "1"], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "via tus, resumed at 10000 bytes, 1 part(s) sent" in done.stdout, done.stdout
    assert "drive.mcap: valid" in done.stdout
    # By default the CLI goes straight to the bucket where the service stores on S3, else through the API.
    other = straight_line_log(tmp_path / "other.mcap", seconds=20.0, road_test_id="rt-other")
    auto = subprocess.run([*cli, str(other)], env=env, capture_output=True, text=True, timeout=300)
    assert auto.returncode == 0, auto.stdout + auto.stderr
    expected = "s3_multipart" if service.env.get("FLEETCAST_STORAGE_BACKEND") == "s3" else "tus"
    assert f"via {expected}, 1 part(s) sent" in auto.stdout, auto.stdout
    assert len(c.get("/v1/areas/up/logs")) == 2
