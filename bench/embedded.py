"""An embedded Fleetcast service for benchmarks: `fleetcast serve` in a fresh home directory, and an
admin client for it. Benchmarks drive it over HTTP, as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from api.cli.client import FleetcastClient
from api.cli.demo import free_port, wait_ready

ROOT = Path(__file__).resolve().parents[1]


@contextmanager
def embedded_service(tmp: Path) -> Iterator[FleetcastClient]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env["FLEETCAST_HOME_DIR"] = str(tmp / "home")
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "api.cli.main", "serve", "--port", str(port)], env=env,
                            cwd=ROOT, stdout=open(tmp / "serve.log", "wb"), stderr=subprocess.STDOUT)
    try:
        url = f"http://127.0.0.1:{port}"
        wait_ready(url, proc)
        yield FleetcastClient(url, (tmp / "home" / "admin-key.txt").read_text().strip())
    finally:
        proc.terminate()
        proc.wait(timeout=60)
