"""`fleetcast demo`: the whole product once, on the embedded setup, over real HTTP.

Starts the service with a real worker process, generates demo logs for a demo area, uploads them,
runs a full job with progress, pulls the bundle and prints its metric report.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import typer

from api.cli.client import FleetcastClient
from api.cli.client_cmds import follow
from api.cli.render import console, print_report
from storage.settings import get_settings

DEMO_AREA = "demo"
# The demo map frame is anchored here; the geofence is a ~1 km box around it.
DEMO_ORIGIN = (37.3861, -122.0839)
# Every model trains in the demo, on a short CPU schedule so that it finishes in a few minutes on a
# laptop: fewer epochs, a capped sample count and a smaller raster than the production defaults (224 px).
DEMO_MODEL_CONFIG = {
    "lstm": {"epochs": 4, "max_train_samples": 4000},
    "semantic_lstm": {"epochs": 2, "max_train_samples": 1200, "raster_px": 96, "width_mult": 0.5},
    "semantic_lstm_uncertainty": {"epochs": 2, "max_train_samples": 1200, "raster_px": 96, "width_mult": 0.5},
    "junction_exit": {"epochs": 6},
    "lane_sequence": {"epochs": 4, "max_train_samples": 4000},
    "pedestrian": {"epochs": 4, "max_train_samples": 3000},
    "scene": {"epochs": 6, "max_train_samples": 6000},
}
DEMO_GEOFENCE = [[-122.0899, 37.3816], [-122.0779, 37.3816], [-122.0779, 37.3906], [-122.0899, 37.3906]]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_ready(url: str, proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise typer.Exit(f"the service exited with code {proc.returncode} before becoming ready")
        try:
            if httpx.get(f"{url}/readyz", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    raise typer.Exit("the service did not become ready in time")


def demo(
    logs: int = typer.Option(4, help="Demo logs to generate"),
    duration_s: float = typer.Option(60.0, help="Length of each demo log"),
    seed: int = typer.Option(0, help="Simulation seed"),
    out: Path = typer.Option(Path("demo-bundle"), help="Where the pulled bundle goes"),
) -> None:
    """Run the main job end to end on the embedded setup and print the metric report."""
    from api.cli.install import install_latest
    from core.bundles.archive import read_verified_bundle
    from core.bundles.signing import TrustedKey
    from core.sim import generate_demo_area

    settings = get_settings()
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    console.rule("[bold]1. Starting the embedded service (SQLite, Celery over SQLite, local storage)")
    proc = subprocess.Popen([sys.executable, "-m", "api.cli.main", "serve", "--port", str(port)],
                            env=os.environ.copy())
    try:
        wait_ready(url, proc)
        key = settings.bootstrap_admin_key_file.read_text().strip()
        c = FleetcastClient(url, key)
        console.rule("[bold]2. Generating demo logs")
        data_dir = settings.home_dir / "demo-data"
        generated = generate_demo_area(data_dir, n_logs=logs, seed=seed, duration_s=duration_s, encoding="mixed")
        console.print(f"{len(generated['logs'])} logs and a map in {data_dir}")
        console.rule("[bold]3. Uploading over HTTP")
        c.ensure_area(DEMO_AREA, DEMO_GEOFENCE, DEMO_ORIGIN, "Synthetic 4-way junction and multi-lane road")
        mv = c.upload_map(DEMO_AREA, Path(generated["map"]))
        summary = mv["summary"]
        console.print(f"map version {mv['version']}: {summary['lanes']} lanes, {summary['junctions']} junction(s), "
                      f"{summary['crosswalks']} crosswalks")
        ids = [c.upload_log(DEMO_AREA, Path(p))["id"] for p in generated["logs"]]
        for row in c.wait_logs(DEMO_AREA, ids):
            st = row["stats"]
            detail = (f"{st['frames']} frames, {st['duration_s']:.0f} s, " + ", ".join(
                f"{n} {t}" for t, n in st["obstacles_by_type"].items() if n)) if st else row["reason"]
            console.print(f"  {row['filename']}: {row['status']} ({detail})")
        console.rule("[bold]4. Running a full job")
        console.print("Every model, on a short CPU schedule (api/cli/demo.py DEMO_MODEL_CONFIG); production "
                      "defaults train longer at 224 px")
        job = c.start_job(DEMO_AREA, config={"models": DEMO_MODEL_CONFIG})
        job = follow(c, job["id"])
        if job["state"] != "succeeded":
            raise typer.Exit(1)
        console.rule("[bold]5. Pulling the bundle, as a vehicle does")
        meta = c.latest_bundle(DEMO_AREA)
        out.mkdir(parents=True, exist_ok=True)
        path = c.download_bundle(meta["id"], out / f"{DEMO_AREA}-v{meta['version']}.tar", meta["sha256"])
        manifest, files = read_verified_bundle(path)
        console.print(f"{path}: version {manifest['version']}, files {sorted(files)}; every sha256 verified")
        trusted = [TrustedKey.from_pem(k["public_key_pem"]) for k in c.get("/v1/signing-keys")]
        installed = install_latest(c, DEMO_AREA, trusted, out / "vehicle")
        console.print(f"installed v{installed.version} at {installed.path}: signature (key {trusted[0].key_id}), "
                      "expiry, area, version and every file checked first")
        cost = manifest["trajectory_cost"]
        console.print(f"trajectory cost weights in the bundle ({cost['source']}): {cost['weights']}")
        console.rule("[bold]6. Metric report")
        print_report(c.report(meta["id"]))
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
