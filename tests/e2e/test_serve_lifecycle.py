"""Stopping `fleetcast serve` stops its embedded worker too: no orphaned worker keeps running. Its
SQLite files are the owner's alone. X-Forwarded-For is believed only from configured proxies."""

import os
import signal
import subprocess

import httpx
import pytest

from tests.support import free_port, start_service, wait_for, wait_http_ready


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie still answers kill(0); it no longer runs.
    with open(f"/proc/{pid}/stat") as fh:
        return fh.read().split()[2] != "Z"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_the_embedded_worker_stops_with_serve(tmp_path, sig):
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env["FLEETCAST_HOME_DIR"] = str(tmp_path / "home")
    port = free_port()
    proc = start_service(env, port, tmp_path / "serve.log")
    try:
        wait_http_ready(f"http://127.0.0.1:{port}", proc, tmp_path / "serve.log")
        workers = wait_for(lambda: _children(proc.pid), 30, "the embedded worker process")
        home = tmp_path / "home"
        for name in ("fleetcast.db", "broker.db", "results.db", "admin-key.txt"):
            assert (home / name).stat().st_mode & 0o777 == 0o600, name
        os.kill(proc.pid, sig)  # the serve process alone, not its process group
        proc.wait(timeout=60)
        wait_for(lambda: not any(_alive(w) for w in workers), 60, "the worker to exit")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


@pytest.mark.parametrize("trusted", ["", "127.0.0.1"])
def test_forwarded_addresses_count_only_from_trusted_proxies(tmp_path, trusted):
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env.update({"FLEETCAST_HOME_DIR": str(tmp_path / "home"), "FLEETCAST_AUTH_FAILURES_PER_MINUTE": "3",
                "FLEETCAST_TRUSTED_PROXIES": trusted})
    port = free_port()
    proc = start_service(env, port, tmp_path / "serve.log")
    try:
        url = f"http://127.0.0.1:{port}"
        wait_http_ready(url, proc, tmp_path / "serve.log")
        # Each request forges a new address. Untrusted, they are all this client: the 4th is limited.
        codes = [httpx.get(f"{url}/v1/areas", headers={"Authorization": "Bearer fc_wrong",
                                                       "X-Forwarded-For": f"203.0.113.{i}"}).status_code
                 for i in range(5)]
        assert codes == ([401] * 5 if trusted else [401, 401, 401, 429, 429]), codes
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


def test_request_heads_are_bounded(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env["FLEETCAST_HOME_DIR"] = str(tmp_path / "home")
    port = free_port()
    proc = start_service(env, port, tmp_path / "serve.log")
    try:
        url = f"http://127.0.0.1:{port}"
        wait_http_ready(url, proc, tmp_path / "serve.log")
        with httpx.Client(base_url=url) as client:
            # Many ordinary requests on one kept-alive connection, each with a few dozen headers.
            for _ in range(3):
                assert client.get("/healthz", headers={f"x-h{i}": "v" for i in range(40)}).status_code == 200
        too_many = httpx.get(f"{url}/healthz", headers={f"x-h{i}": "v" for i in range(150)})
        assert too_many.status_code == 431 and "100 headers" in too_many.text
        too_big = httpx.get(f"{url}/healthz", headers={"x-big": "a" * (1024 * 1024)})
        assert too_big.status_code == 431
        assert httpx.get(f"{url}/healthz").status_code == 200
        # A body, however large, is no part of the head: the upload route answers (here: no key).
        upload = httpx.post(f"{url}/v1/areas/none/logs", content=b"x" * (3 * 1024 * 1024))
        assert upload.status_code == 401, upload.text
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
