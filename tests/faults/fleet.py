"""A production-shaped Fleetcast on one machine for fault tests: Postgres, Redis, local storage, an
API process and named Celery workers, each its own process group so a test can SIGKILL any of them."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from api.cli.client import FleetcastClient
from core.models.registry import BASELINES
from tests.support import free_port, start_worker, stop, straight_line_log, wait_for, wait_http_ready

CLI = [sys.executable, "-m", "api.cli.main"]
GEOFENCE = [[-118.365, 34.135], [-118.355, 34.135], [-118.355, 34.145], [-118.365, 34.145]]
# The reaper on a test's time scale: beats every second, a stage silent for 10 s is lost.
FAST_REAPER = {"FLEETCAST_REAPER_INTERVAL_S": "1", "FLEETCAST_STAGE_HEARTBEAT_INTERVAL_S": "1",
               "FLEETCAST_STAGE_HEARTBEAT_TIMEOUT_S": "10", "FLEETCAST_STAGE_PICKUP_TIMEOUT_S": "30"}


@dataclass
class Fleet:
    tmp: Path
    env: dict[str, str]
    url: str = ""
    key: str = ""
    api: subprocess.Popen | None = None
    workers: dict[str, subprocess.Popen] = field(default_factory=dict)
    _client: FleetcastClient | None = field(default=None, repr=False)
    _client_url: str = field(default="", repr=False)

    @classmethod
    def create(cls, tmp: Path, database_url: str, broker_url: str, **extra: str) -> Fleet:
        env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
        env.update({"FLEETCAST_HOME_DIR": str(tmp / "home"), "FLEETCAST_DATABASE_URL": database_url,
                    "FLEETCAST_BROKER_URL": broker_url, "FLEETCAST_RESULT_BACKEND": broker_url,
                    **FAST_REAPER, **extra})
        fleet = cls(tmp, env)
        subprocess.run([*CLI, "migrate"], env=env, check=True, capture_output=True)
        fleet.key = subprocess.run([*CLI, "keys", "create", "--role", "admin", "--areas", "*"], env=env, check=True,
                                   capture_output=True, text=True).stdout.strip().splitlines()[-1]
        return fleet

    @property
    def home(self) -> Path:
        return Path(self.env["FLEETCAST_HOME_DIR"])

    def start_api(self) -> None:
        port = free_port()
        log = self.tmp / f"api-{port}.log"
        self.api = subprocess.Popen([*CLI, "serve", "--port", str(port), "--no-worker", "--no-migrate"],
                                    env=self.env, stdout=open(log, "wb"), stderr=subprocess.STDOUT,
                                    start_new_session=True)
        self.url = f"http://127.0.0.1:{port}"
        wait_http_ready(self.url, self.api, log)

    def start_worker(self, name: str, queues: str = "cpu,gpu") -> subprocess.Popen:
        proc = start_worker(self.env, self.tmp / f"worker-{name}.log", queues=queues)
        self.workers[name] = proc
        return proc

    def stop_worker(self, name: str) -> None:
        stop(self.workers.pop(name))

    def kill_worker(self, name: str) -> None:
        """SIGKILL the worker's whole process group: its main process and the pool child running the
        task die at once, as when the machine is lost; nothing gets to ack or clean up."""
        proc = self.workers.pop(name)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()

    def client(self) -> FleetcastClient:
        # One client for the fleet's life: polling loops call this many times a second.
        if self._client is None or self._client_url != self.url:
            self._client, self._client_url = FleetcastClient(self.url, self.key), self.url
        return self._client

    def stop_all(self) -> None:
        if self._client is not None:
            self._client.close()
        for proc in [*self.workers.values(), *([self.api] if self.api else [])]:
            stop(proc)
        self.workers.clear()

    def worker_log(self, name: str) -> str:
        return (self.tmp / f"worker-{name}.log").read_text(errors="replace")[-4000:]


def prepare_area(fleet: Fleet, area: str = "faults", n_logs: int = 3) -> list[str]:
    """An area with `n_logs` valid logs; returns their ids (the last one is for evaluation)."""
    c = fleet.client()
    c.ensure_area(area, GEOFENCE, (34.14, -118.36), "fault tests")
    ids = []
    for i in range(n_logs):
        path = straight_line_log(fleet.tmp / f"{area}-{i}.mcap", n_tracks=3 + i, seconds=14.0,
                                 road_test_id=f"{area}-rt-{i}")
        ids.append(c.upload_log(area, path)["id"])
    rows = c.wait_logs(area, ids, timeout_s=120)
    assert all(r["status"] == "valid" for r in rows), rows
    return ids


def job_body(log_ids: list[str], lstm_epochs: int = 0) -> dict:
    """A job on the analytic baselines, plus an LSTM trained for `lstm_epochs` (a train stage long
    enough to be interrupted)."""
    models = list(BASELINES) + (["lstm"] if lstm_epochs else [])
    config = {"models": {"lstm": {"epochs": lstm_epochs, "hidden": 16, "embed": 8}}} if lstm_epochs else {}
    return {"log_ids": log_ids, "eval_log_ids": [log_ids[-1]], "models": models, "config": config}


def stage_of(job: dict, name: str) -> dict:
    return next(s for s in job["stages"] if s["name"] == name)


def wait_stage(fleet: Fleet, job_id: str, name: str, min_progress: float, timeout_s: float = 180) -> dict:
    def reached() -> dict | None:
        job = fleet.client().get(f"/v1/jobs/{job_id}")
        st = stage_of(job, name)
        if job["state"] in ("failed", "cancelled", "succeeded"):
            raise AssertionError(f"job ended before stage {name} reached {min_progress}: {job}")
        return job if st["state"] == "running" and st["progress"] >= min_progress else None

    return wait_for(reached, timeout_s, f"stage {name} at {min_progress:.0%}", interval_s=0.2)
