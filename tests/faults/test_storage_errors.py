"""Storage errors surface as a failed stage with the reason, and other work goes on: S3 answering
503 to one area's bundle writes fails that job at `package` while another area's job succeeds; a full
disk fails the job that hit it (and refuses an upload with nothing recorded), and once space is back a
retry succeeds."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from api.cli.client import FleetcastClient
from tests.faults.fleet import GEOFENCE, job_body
from tests.faults.s3_fault_proxy import S3FaultProxy
from tests.support import free_port, start_service, stop, straight_line_log, wait_for, wait_http_ready

pytestmark = [pytest.mark.slow]


def _embedded(tmp: Path, **extra: str) -> tuple[subprocess.Popen, FleetcastClient]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env.update({"FLEETCAST_HOME_DIR": str(tmp / "home"), **extra})
    port = free_port()
    proc = start_service(env, port, tmp / "serve.log")
    url = f"http://127.0.0.1:{port}"
    wait_http_ready(url, proc, tmp / "serve.log")
    key = wait_for(lambda: (tmp / "home" / "admin-key.txt").read_text().strip(), 30, "admin key")
    return proc, FleetcastClient(url, key)


def _area_with_logs(c: FleetcastClient, tmp: Path, area: str) -> tuple[str, list[str]]:
    row = c.ensure_area(area, GEOFENCE, (34.14, -118.36), "storage faults")
    ids = [c.upload_log(area, straight_line_log(tmp / f"{area}-{i}.mcap", n_tracks=3 + i, seconds=14.0,
                                                road_test_id=f"{area}-{i}"))["id"] for i in range(3)]
    assert all(r["status"] == "valid" for r in c.wait_logs(area, ids, timeout_s=120))
    return row["id"], ids


@pytest.fixture
def s3(tmp_path):
    moto_bin = shutil.which("moto_server", path=str(Path(sys.executable).parent)) or "moto_server"
    port = free_port()
    moto = subprocess.Popen([moto_bin, "-H", "127.0.0.1", "-p", str(port)], stdout=open(tmp_path / "moto.log", "wb"),
                            stderr=subprocess.STDOUT, start_new_session=True)
    wait_for(lambda: _up(f"http://127.0.0.1:{port}/"), 30, "moto S3 server")
    import boto3

    boto3.client("s3", endpoint_url=f"http://127.0.0.1:{port}", region_name="us-east-1", aws_access_key_id="t",
                 aws_secret_access_key="t").create_bucket(Bucket="faults")
    proxy = S3FaultProxy(port)
    yield proxy
    proxy.close()
    stop(moto)


def _up(url: str) -> bool:
    try:
        return httpx.get(url, timeout=2).status_code < 500
    except httpx.HTTPError:
        return False


def test_s3_503s_fail_one_areas_job_at_package_and_the_other_job_goes_on(tmp_path, s3):
    proc, c = _embedded(tmp_path, FLEETCAST_STORAGE_BACKEND="s3", FLEETCAST_S3_BUCKET="faults",
                        FLEETCAST_S3_ENDPOINT_URL=f"http://127.0.0.1:{s3.port}", FLEETCAST_S3_ACCESS_KEY_ID="t",
                        FLEETCAST_S3_SECRET_ACCESS_KEY="t")
    try:
        bad_id, bad_logs = _area_with_logs(c, tmp_path, "bad")
        _, good_logs = _area_with_logs(c, tmp_path, "good")
        s3.fail = lambda method, path: method in ("PUT", "POST") and f"/bundles/{bad_id}/" in path
        bad = c.start_job("bad", **job_body(bad_logs))
        good = c.start_job("good", **job_body(good_logs))
        bad, good = c.follow_job(bad["id"], timeout_s=180), c.follow_job(good["id"], timeout_s=180)
        assert good["state"] == "succeeded" and good["bundle_id"]
        assert bad["state"] == "failed" and bad["reason"].startswith("stage package failed: S3 upload failed"), bad
        assert "SlowDown" in bad["reason"] and len(s3.failed) >= 2  # botocore retried before giving up
        assert c.get("/v1/areas/bad/bundles") == []
        s3.fail = lambda method, path: False
        c.post(f"/v1/jobs/{bad['id']}/retry")
        assert c.follow_job(bad["id"], timeout_s=180)["state"] == "succeeded"
    finally:
        stop(proc)


@pytest.fixture
def small_disk(tmp_path):
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=6m", "tmpfs", str(mount)], capture_output=True,
                          text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs for the disk-full test (needs root): {done.stderr.strip()}")
    yield mount
    subprocess.run(["umount", "-l", str(mount)], capture_output=True)


def test_a_full_disk_fails_the_stage_with_the_reason_and_a_retry_succeeds_once_space_is_back(tmp_path, small_disk):
    proc, c = _embedded(tmp_path, FLEETCAST_STORAGE_DIR=str(small_disk))
    try:
        _, logs = _area_with_logs(c, tmp_path, "full")
        filler = small_disk / "filler"
        with open(filler, "wb") as fh, pytest.raises(OSError):
            while True:
                fh.write(b"\0" * 65536)
                fh.flush()
        job = c.follow_job(c.start_job("full", **job_body(logs))["id"], timeout_s=180)
        assert job["state"] == "failed" and "No space left on device" in job["reason"], job
        failed = [st for st in job["stages"] if st["state"] == "failed"]
        assert len(failed) == 1 and "No space left on device" in failed[0]["reason"]

        extra = straight_line_log(tmp_path / "extra.mcap", n_tracks=6, seconds=20.0, road_test_id="extra")
        r = c.http.post("/v1/areas/full/logs", content=extra.read_bytes())
        assert r.status_code == 503 and "No space left on device" in r.json()["message"], r.text
        assert len(c.get("/v1/areas/full/logs")) == 3  # the refused upload recorded nothing

        filler.unlink()
        c.post(f"/v1/jobs/{job['id']}/retry")
        assert c.follow_job(job["id"], timeout_s=180)["state"] == "succeeded"
    finally:
        stop(proc)
