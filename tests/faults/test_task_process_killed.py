"""The pool process running `train` is SIGKILLed, as the kernel's OOM killer does, on the embedded
setup: the worker's main process sees it lost, hands the message back to the broker, a fresh pool
process takes it and training resumes; the job succeeds with one bundle and no orphans."""

from __future__ import annotations

import os
import signal
import subprocess

import pytest

from api.cli.client import FleetcastClient
from tests.faults.fleet import GEOFENCE, job_body, stage_of
from tests.faults.orphans import orphans
from tests.support import free_port, start_service, stop, straight_line_log, wait_for, wait_http_ready

pytestmark = [pytest.mark.slow]


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


def test_an_oom_killed_task_process_is_replaced_and_the_job_succeeds_once(tmp_path):
    home = tmp_path / "home"
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env["FLEETCAST_HOME_DIR"] = str(home)
    port = free_port()
    proc = start_service(env, port, tmp_path / "serve.log")
    try:
        url = f"http://127.0.0.1:{port}"
        wait_http_ready(url, proc, tmp_path / "serve.log")
        c = FleetcastClient(url, (home / "admin-key.txt").read_text().strip())
        c.ensure_area("oom", GEOFENCE, (34.14, -118.36), "fault tests")
        ids = [c.upload_log("oom", straight_line_log(tmp_path / f"{i}.mcap", n_tracks=3 + i, seconds=14.0,
                                                     road_test_id=f"oom-{i}"))["id"] for i in range(3)]
        assert all(r["status"] == "valid" for r in c.wait_logs("oom", ids, timeout_s=120))
        (worker_main,) = wait_for(lambda: _children(proc.pid), 30, "the embedded worker")
        job = c.start_job("oom", **job_body(ids, lstm_epochs=12))

        def training() -> bool:
            st = stage_of(c.get(f"/v1/jobs/{job['id']}"), "train")
            return st["state"] == "running" and st["progress"] >= 0.2

        wait_for(training, 180, "train to be under way")
        (pool_process,) = _children(worker_main)
        os.kill(pool_process, signal.SIGKILL)

        done = c.follow_job(job["id"], timeout_s=240)
        assert done["state"] == "succeeded", done
        assert stage_of(done, "train")["attempts"] == 2 and done["run"] == 1  # the broker redelivered it
        assert [b["version"] for b in c.get("/v1/areas/oom/bundles")] == [1]
        assert orphans(home) == []
    finally:
        stop(proc)
