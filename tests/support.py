"""Helpers shared by API and end-to-end tests: processes, keys, polling."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx


def start_worker(env: dict[str, str], log_path: Path, queues: str = "cpu,gpu") -> subprocess.Popen:
    cmd = [sys.executable, "-m", "celery", "-A", "workers.celery_app:celery_app", "worker", "-Q", queues,
           "--concurrency", "1", "--loglevel", "info", "--without-gossip", "--without-mingle"]
    return subprocess.Popen(cmd, env=env, stdout=open(log_path, "wb"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def start_service(env: dict[str, str], port: int, log_path: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "api.cli.main", "serve", "--port", str(port)]
    return subprocess.Popen(cmd, env=env, stdout=open(log_path, "wb"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def stop(proc: subprocess.Popen, timeout_s: float = 20.0) -> None:
    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def wait_for(check: Callable[[], Any], timeout_s: float, what: str, interval_s: float = 0.2) -> Any:
    deadline = time.monotonic() + timeout_s
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(interval_s)


def wait_http_ready(url: str, proc: subprocess.Popen, log_path: Path, timeout_s: float = 90.0) -> None:
    def ready() -> bool:
        if proc.poll() is not None:
            raise AssertionError(f"service exited ({proc.returncode}):\n{log_path.read_text()[-4000:]}")
        try:
            return httpx.get(f"{url}/readyz", timeout=2).status_code == 200
        except httpx.HTTPError:
            return False

    wait_for(ready, timeout_s, f"{url}/readyz")


def free_port() -> int:
    from api.cli.demo import free_port as _free_port

    return _free_port()


def straight_line_log(path: Path, n_tracks: int = 4, seconds: float = 12.0, road_test_id: str = "rt",
                      encoding: str = "json") -> Path:
    """A small valid log: vehicles on straight lines at constant speed, 10 Hz."""
    from core.logs.contract import DriveLog, LogMetadata, Obstacle, ObstacleType, PerceptionFrame
    from core.logs.writer import write_log

    frames = []
    for k in range(int(seconds * 10)):
        t = k * 0.1
        obstacles = [
            Obstacle(f"car-{i}", ObstacleType.VEHICLE, 2.0 * i + (3.0 + i) * t, 3.5 * i, 0.0, 3.0 + i, 0.0, 4.5, 1.8)
            for i in range(n_tracks)
        ]
        frames.append(PerceptionFrame(1_700_000_000_000_000_000 + k * 100_000_000, obstacles))
    write_log(path, DriveLog(frames, LogMetadata(road_test_id=road_test_id, vehicle_id="v1", area="alpha")),
              encoding=encoding)
    return path


def raw_json_log(path: Path, frames: list[dict], topic: str = "/perception/obstacles") -> Path:
    """Write frames as a third party would, with the plain mcap writer: no project code involved,
    so a test can produce logs that the project's own writer would refuse to write."""
    import json

    from mcap.writer import Writer

    schema_path = Path(__file__).resolve().parents[1] / "core/logs/schemas/perception_frame.schema.json"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("fleetcast.log.PerceptionFrame", "jsonschema", schema_path.read_bytes())
        cid = w.register_channel(topic, "json", sid)
        for f in frames:
            t = int(f["timestamp_ns"])
            w.add_message(cid, log_time=t, publish_time=t, data=json.dumps(f).encode())
        w.finish()
    return path


def obstacle_dict(track_id: str, x: float, y: float = 0.0, vx: float = 3.0) -> dict:
    return {"track_id": track_id, "type": "vehicle", "x": x, "y": y, "heading": 0.0, "vx": vx, "vy": 0.0,
            "length": 4.5, "width": 1.8}


@dataclass
class ArrayTrack:
    """A hand-built track with the fields of core.logs.tracks.Track that features read."""

    timestamps_ns: Any
    x: Any
    y: Any
    heading: Any
    vx: Any
    vy: Any
    type: str
    length: float = 1.0
    width: float = 1.0
