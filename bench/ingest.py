"""Resumable ingest (issue targets in docs/benchmarks.md, "Resumable ingest"):

    .venv/bin/python bench/ingest.py interrupted [--gib 2] [--backend embedded|production]
    .venv/bin/python bench/ingest.py direct [--files 4] [--mib 256]

`interrupted`: one file of --gib GiB through the API with tus (16 MiB parts), its link dropped in the
middle of three parts; reports the parts sent and re-sent, whether one copy with the right sha256 is
stored, and the API process's resident memory against its baseline (sampled every 50 ms).

`direct`: production (Postgres, Redis) on moto's S3 server. The same files go through the API (tus) and
then straight to the bucket (presigned S3 parts), each path timed from the first byte until every log is
recorded (verified by a worker), while a poller reads a job's status in a loop; reports MB/s per path
and the poll latency's p50 / p99 during each.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import httpx
import load_service
from load_measure import MemorySampler, percentile
from machine import describe

from api.cli.client import FleetcastClient
from api.cli.demo import free_port
from api.cli.resumable_client import ResumableUploader, file_sha256

GEOFENCE = [[-118.365, 34.135], [-118.355, 34.135], [-118.355, 34.145], [-118.365, 34.145]]
BLOCK = 64 * 1024 * 1024


def make_file(path: Path, nbytes: int, seed: int) -> Path:
    """Incompressible bytes, written a block at a time (a fresh block per file, so no two files share a hash)."""
    block = hashlib.sha256(str(seed).encode()).digest() * (BLOCK // 32)
    block = bytes(a ^ b for a, b in zip(block[:4096], os.urandom(4096), strict=True)) + block[4096:]
    with open(path, "wb") as fh:
        left = nbytes
        while left > 0:
            fh.write(block[: min(left, BLOCK)])
            left -= BLOCK
    return path


class _Broken(httpx.SyncByteStream):
    """A request body whose link drops after `after` bytes (at a chunk's end)."""

    def __init__(self, stream: httpx.SyncByteStream, after: int) -> None:
        self.stream, self.after = stream, after

    def __iter__(self):
        sent = 0
        for chunk in self.stream:
            yield chunk[: max(1, self.after - sent)]
            sent += len(chunk)
            if sent >= self.after:
                raise httpx.WriteError("link dropped")


class Dropping(httpx.HTTPTransport):
    """The link drops in the middle of chosen PATCH bodies (1-based), as a vehicle's cellular link does.
    tests/e2e/test_resumable_uploads.py uses it too."""

    def __init__(self, drop: set[int], after: int = 8 * 1024 * 1024) -> None:
        super().__init__()
        self.drop, self.after, self.patches = drop, after, 0

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        if request.method == "PATCH":
            self.patches += 1
            if self.patches in self.drop:
                request.stream = _Broken(request.stream, self.after)
        return super().handle_request(request)


def _area(c: FleetcastClient, name: str) -> None:
    c.post("/v1/areas", {"name": name, "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36})


def interrupted(args: argparse.Namespace, tmp: Path) -> dict:
    size = int(args.gib * 1024**3)
    path = make_file(tmp / "big.bin", size, 1)
    sha = file_sha256(path)
    part = 16 * 1024 * 1024
    parts = -(-size // part)
    drops = {parts // 4, parts // 2, 3 * parts // 4}
    with load_service.start(args.backend, tmp) as svc:
        c = FleetcastClient(svc.url, svc.key, timeout_s=120)
        _area(c, "ingest")
        time.sleep(2.0)
        baseline = load_service.rss_bytes(svc.api_pid)
        transport = Dropping(drops)
        c.http = httpx.Client(base_url=svc.url, headers=c.http.headers, transport=transport, timeout=120)
        sampler = MemorySampler(svc)
        sampler.start()
        t0 = time.perf_counter()
        out = ResumableUploader(c, part_bytes=part, max_wait_s=2.0).tus("ingest", path, sha)
        seconds = time.perf_counter() - t0
        sampler.stop_event.set()
        sampler.join()
        log = c.get(f"/v1/areas/ingest/logs/{out.log_id}")
        copies = [p for p in svc.storage_dir.rglob("*") if p.is_file() and p.stat().st_size == size]
        stored_sha = file_sha256(copies[0]) if len(copies) == 1 else None
        leftovers = [p for p in (svc.storage_dir / "uploads").rglob("*") if p.is_file()] \
            if (svc.storage_dir / "uploads").exists() else []
        return {"backend": svc.description, "bytes": size, "parts": parts, "interruptions": len(drops),
                "patches_sent": transport.patches, "re_sent_parts": transport.patches - parts,
                "retries": out.retries, "seconds_to_log": round(seconds, 1),
                "mb_per_s": round(size / seconds / 1e6, 1), "log_sha256_ok": log["sha256"] == sha,
                "copies_of_size": len(copies), "stored_sha256_ok": stored_sha == sha,
                "upload_leftovers": len(leftovers), "api_rss_baseline_mib": round(baseline / 2**20, 1),
                "api_rss_peak_mib": round(sampler.api_peak / 2**20, 1),
                "api_rss_growth_mib": round((sampler.api_peak - baseline) / 2**20, 1)}


@contextmanager
def moto_server(tmp: Path):
    port = free_port()
    exe = shutil.which("moto_server", path=str(Path(sys.executable).parent)) or "moto_server"
    proc = subprocess.Popen([exe, "-H", "127.0.0.1", "-p", str(port)], stdout=open(tmp / "moto.log", "wb"),
                            stderr=subprocess.STDOUT, start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                httpx.get(url, timeout=1)
                break
            except httpx.HTTPError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        import boto3

        boto3.client("s3", endpoint_url=url, region_name="us-east-1", aws_access_key_id="bench",
                     aws_secret_access_key="bench").create_bucket(Bucket="fleetcast-bench")
        yield url, proc.pid
    finally:
        proc.terminate()
        proc.wait(30)


class Poller(threading.Thread):
    """A client reading an area's status in a loop, as dashboards and vehicles do."""

    def __init__(self, url: str, key: str, path: str) -> None:
        super().__init__(daemon=True)
        self.http = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=30)
        self.path, self.stop_event, self.samples, self.marks = path, threading.Event(), [], []

    def run(self) -> None:
        while not self.stop_event.is_set():
            t = time.perf_counter()
            self.http.get(self.path).raise_for_status()
            self.samples.append((t, time.perf_counter() - t))
            self.stop_event.wait(0.05)

    def between(self, a: float, b: float) -> list[float]:
        return [d for t, d in self.samples if a <= t <= b]


def direct(args: argparse.Namespace, tmp: Path) -> dict:
    files = [make_file(tmp / f"f{i}.bin", args.mib * 1024 * 1024, 10 + i) for i in range(args.files)]
    shas = [file_sha256(f) for f in files]
    total = sum(f.stat().st_size for f in files)
    out: dict = {"files": args.files, "mib_each": args.mib, "direct_part_mib": args.direct_part_mib}
    with moto_server(tmp) as (s3_url, _), load_service.start("production", tmp, settings={
            "FLEETCAST_STORAGE_BACKEND": "s3", "FLEETCAST_S3_ENDPOINT_URL": s3_url,
            "FLEETCAST_S3_BUCKET": "fleetcast-bench", "FLEETCAST_S3_ACCESS_KEY_ID": "bench",
            "FLEETCAST_S3_SECRET_ACCESS_KEY": "bench",
            "FLEETCAST_DIRECT_PART_BYTES": str(args.direct_part_mib * 1024 * 1024)}) as svc:
        c = FleetcastClient(svc.url, svc.key, timeout_s=300)
        out["backend"] = svc.description.replace("local storage directory", "moto's S3 server")
        for area in ("through_api", "direct"):
            _area(c, area)
        poller = Poller(svc.url, svc.key, "/v1/areas/through_api")
        poller.start()
        time.sleep(2.0)
        for area, via in (("through_api", "tus"), ("direct", "direct")):
            up = ResumableUploader(c, part_bytes=16 * 1024 * 1024)
            send = functools.partial(up.tus if via == "tus" else up.direct, area)
            t0 = time.perf_counter()
            with ThreadPoolExecutor(len(files)) as pool:  # every file at once, as a depot's uploader does
                results = list(pool.map(send, files, shas))
            t1 = time.perf_counter()
            lat = poller.between(t0, t1)
            sent = max(r.sent_s for r in results)
            out[via] = {"seconds_to_stored": round(sent, 1), "stored_mb_per_s": round(total / sent / 1e6, 1),
                        "seconds_to_logs": round(t1 - t0, 1), "mb_per_s": round(total / (t1 - t0) / 1e6, 1),
                        "logs": len({r.log_id for r in results}), "polls": len(lat),
                        "poll_p50_ms": round(percentile(lat, 0.5) * 1e3, 1),
                        "poll_p99_ms": round(percentile(lat, 0.99) * 1e3, 1)}
        poller.stop_event.set()
        poller.join()
    out["direct_over_api"] = round(out["direct"]["mb_per_s"] / out["tus"]["mb_per_s"], 2)
    out["direct_over_api_stored"] = round(out["direct"]["stored_mb_per_s"] / out["tus"]["stored_mb_per_s"], 2)
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("scenario", choices=("interrupted", "direct"))
    parser.add_argument("--gib", type=float, default=2.0)
    parser.add_argument("--backend", choices=("embedded", "production"), default="embedded")
    parser.add_argument("--files", type=int, default=4)
    parser.add_argument("--mib", type=int, default=256)
    parser.add_argument("--direct-part-mib", type=int, default=16, help="FLEETCAST_DIRECT_PART_BYTES, in MiB")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    print(f"machine: {describe()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="fleetcast-ingest-") as tmp:
        result = (interrupted if args.scenario == "interrupted" else direct)(args, Path(tmp))
    print(json.dumps(result, indent=1))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
