"""The API process is SIGKILLed while a log streams in: no log row remains, the partial spool file is
removed at the next start (its owner is dead; no hour-long wait), and the same file uploads cleanly
afterwards."""

from __future__ import annotations

import hashlib
import os
import signal
import threading
import time

import httpx

from tests.support import free_port, start_service, stop, straight_line_log, wait_for, wait_http_ready

GEOFENCE = [[-118.365, 34.135], [-118.355, 34.135], [-118.355, 34.145], [-118.365, 34.145]]


def _serve(env, home, tmp_path):
    port = free_port()
    proc = start_service(env, port, tmp_path / f"serve-{port}.log")
    url = f"http://127.0.0.1:{port}"
    wait_http_ready(url, proc, tmp_path / f"serve-{port}.log")
    return proc, url


def test_a_killed_upload_leaves_no_row_and_its_spool_is_removed_at_the_next_start(tmp_path):
    home = tmp_path / "home"
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env["FLEETCAST_HOME_DIR"] = str(home)
    proc, url = _serve(env, home, tmp_path)
    key = (home / "admin-key.txt").read_text().strip()
    h = {"Authorization": f"Bearer {key}"}
    httpx.post(f"{url}/v1/areas", headers=h, json={"name": "kill", "geofence": GEOFENCE, "origin_lat": 34.14,
                                                   "origin_lon": -118.36}).raise_for_status()
    log = straight_line_log(tmp_path / "log.mcap", seconds=30.0)
    data = log.read_bytes()
    spool = home / "spool" / "uploads"

    head = data + bytes(6 * 1024 * 1024)  # past the spool's 4 MiB write batch, so bytes reach the disk

    def slow_body():
        yield head
        time.sleep(60)  # the server dies while waiting for the rest
        yield data

    def upload():
        try:
            httpx.post(f"{url}/v1/areas/kill/logs", headers=h, content=slow_body(), timeout=90)
        except httpx.HTTPError:
            pass  # the connection drops when the server dies

    sender = threading.Thread(target=upload, daemon=True)
    sender.start()
    partial = wait_for(lambda: [p for p in spool.glob("up-*") if p.stat().st_size > 0], 30, "a partial upload")
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert all(p.exists() for p in partial)  # nothing ran to clean up: the process just vanished

    proc, url = _serve(env, home, tmp_path)
    try:
        assert list(spool.iterdir()) == []
        assert httpx.get(f"{url}/v1/areas/kill/logs", headers=h).json() == []
        r = httpx.post(f"{url}/v1/areas/kill/logs", headers=h, content=data, params={"filename": "log.mcap"})
        assert r.status_code == 201 and r.json()["sha256"] == hashlib.sha256(data).hexdigest()
    finally:
        stop(proc)
