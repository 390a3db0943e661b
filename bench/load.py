"""The API under load: status pollers and large streamed uploads at once, on a service started here.

    .venv/bin/python bench/load.py --backend embedded|production [--seconds 60] [--pollers 50]
        [--uploads 5] [--upload-mb 200] [--poll-interval-s 0.5] [--once] [--upload-rate-mb-s 0]
        [--tmp DIR] [--json OUT.json]

For `--seconds`, `--pollers` clients poll `GET /v1/jobs/{id}` (a finished two-log `validate` job set
up first) and `--uploads` clients each stream `--upload-mb` MB bodies to `POST /v1/areas/{area}/logs`,
starting a new body with a new seed until the time is up (or exactly one each with `--once`), as
fast as they can unless `--upload-rate-mb-s` paces them. A poller waits `--poll-interval-s` after
each answer, as `FleetcastClient.follow_job` does; 0 polls back to back. The bodies are seeded
random bytes made chunk by chunk, so neither side holds one whole; they are not MCAP, so the worker
rejects each on its first 8 bytes (a cheap read, no decode).

Reported: poll latency p50/p99 as the client sees it (and the server's own histogram from /metrics),
total upload throughput (bytes / wall time from the first upload's start to the last one's end),
peak resident memory of the API process (VmHWM) and of the worker, CPU seconds of each, and the
correctness checks: every upload listed with the client's sha256 and size, its stored blob's own
sha256, and no spool file left behind. MB is 10^6 bytes. Uploaders run in a separate client process
so that making and hashing bodies does not delay the pollers' event loop; that client still shares
the machine's CPUs with the service. Figures go to docs/benchmarks.md with the machine.
"""

from __future__ import annotations

import argparse
import asyncio
import hashlib
import json
import multiprocessing
import random
import re
import resource
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import load_service
import numpy as np
from machine import describe

AREA = "load"
GEOFENCE = [[-118.37, 34.13], [-118.35, 34.13], [-118.35, 34.15], [-118.37, 34.15]]
MB = 10**6
CHUNK_BYTES = 1024 * 1024  # what the client hands the socket at a time
TARGET_POLL_P99_S = 0.100
TARGET_UPLOAD_MB_S = 100.0


# Bodies: deterministic, made and hashed chunk by chunk.

def body_chunks(seed: int, size: int, chunk_bytes: int = CHUNK_BYTES) -> Iterator[bytes]:
    rng = np.random.default_rng(seed)
    left = size
    while left > 0:
        n = min(chunk_bytes, left)
        yield rng.bytes(n)
        left -= n


def _upload_one(client: httpx.Client, area: str, seed: int, size: int, rate_bytes_s: float = 0.0) -> dict:
    digest = hashlib.sha256()

    def stream() -> Iterator[bytes]:
        sent, t0 = 0, time.monotonic()
        for chunk in body_chunks(seed, size):
            if rate_bytes_s:  # paced: never ahead of the rate
                time.sleep(max(0.0, t0 + sent / rate_bytes_s - time.monotonic()))
            digest.update(chunk)
            sent += len(chunk)
            yield chunk

    record = {"seed": seed, "bytes": size, "started": time.monotonic()}
    try:
        # Content-Length given, so httpx sends the body plainly instead of chunked.
        r = client.post(f"/v1/areas/{area}/logs", content=stream(), params={"filename": f"load-{seed}.bin"},
                        headers={"Content-Length": str(size), "Content-Type": "application/octet-stream"})
        record.update(status=r.status_code, body=r.json() if r.headers.get("content-type", "").startswith(
            "application/json") else r.text[:500])
    except httpx.HTTPError as e:  # a failed upload is a finding: recorded, and the checks fail
        record.update(status=None, body=f"{type(e).__name__}: {e}")
    record.update(ended=time.monotonic(), sha256=digest.hexdigest())
    return record


def uploader_process(url: str, key: str, area: str, uploaders: int, size: int, seconds: float, once: bool,
                     rate_mb_s: float, conn) -> None:  # noqa: ANN001 - a multiprocessing Connection
    """The uploading client, in a process of its own: `uploaders` threads, one connection each."""
    conn.send("ready")
    start_at = conn.recv()
    time.sleep(max(0.0, start_at - time.monotonic()))
    deadline = start_at + seconds
    records: list[dict] = []
    lock = threading.Lock()

    def run(index: int) -> None:
        with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"},
                          timeout=httpx.Timeout(600.0)) as client:
            k = 0
            while k == 0 or (not once and time.monotonic() < deadline):
                record = _upload_one(client, area, 1_000_000 * (index + 1) + k, size, rate_mb_s * MB / uploaders)
                record["uploader"] = index
                with lock:
                    records.append(record)
                k += 1

    threads = [threading.Thread(target=run, args=(i,)) for i in range(uploaders)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    usage = resource.getrusage(resource.RUSAGE_SELF)
    conn.send({"records": records, "cpu_s": usage.ru_utime + usage.ru_stime, "max_rss_bytes": usage.ru_maxrss * 1024})


# Pollers: one event loop, one connection per poller.

async def _poller(client: httpx.AsyncClient, path: str, start_at: float, deadline: float, interval_s: float,
                  offset_s: float, latencies: list[float], failures: list[str]) -> None:
    await asyncio.sleep(max(0.0, start_at + offset_s - time.monotonic()))
    while time.monotonic() < deadline:
        t0 = time.perf_counter()
        try:
            r = await client.get(path)
        except httpx.HTTPError as e:
            failures.append(f"{type(e).__name__}: {e}")
            continue
        latencies.append(time.perf_counter() - t0)
        if r.status_code != 200:
            failures.append(f"HTTP {r.status_code}: {r.text[:200]}")
        if interval_s:
            await asyncio.sleep(interval_s)


async def _loop_lag(start_at: float, deadline: float, lags: list[float]) -> None:
    """How late the pollers' own event loop wakes up: client-side delay inside the measured latencies."""
    await asyncio.sleep(max(0.0, start_at - time.monotonic()))
    while time.monotonic() < deadline:
        t = time.perf_counter()
        await asyncio.sleep(0.01)
        lags.append(time.perf_counter() - t - 0.01)


async def poll_phase(url: str, key: str, job_id: str, pollers: int, start_at: float, seconds: float,
                     interval_s: float) -> dict:
    latencies: list[float] = []
    failures: list[str] = []
    lags: list[float] = []
    deadline = start_at + seconds
    rng = random.Random(0)  # staggered starts, so the pollers do not fire in lockstep
    limits = httpx.Limits(max_connections=pollers, max_keepalive_connections=pollers)
    async with httpx.AsyncClient(base_url=url, headers={"Authorization": f"Bearer {key}"}, limits=limits,
                                 timeout=httpx.Timeout(60.0)) as client:
        await asyncio.gather(
            _loop_lag(start_at, deadline, lags),
            *(_poller(client, f"/v1/jobs/{job_id}", start_at, deadline, interval_s,
                      rng.uniform(0.0, interval_s), latencies, failures) for _ in range(pollers)))
    return {"latencies_s": latencies, "failures": failures, "loop_lag_s": lags}


# Resident memory, sampled while the load runs.

class MemorySampler(threading.Thread):
    """Samples the resident set of the API process and of the worker processes every `period_s`; the
    process trees are re-read once a second (a worker may fork)."""

    def __init__(self, service: load_service.Service, period_s: float = 0.05) -> None:
        super().__init__(daemon=True)
        self.service, self.period_s = service, period_s
        self.stop_event = threading.Event()
        self.api_peak = 0
        self.worker_peak = 0

    def worker_pids(self) -> list[int]:
        pids = list(self.service.worker_pids)
        for root in self.service.worker_pids:
            pids += load_service.descendants(root)
        return pids + load_service.descendants(self.service.api_pid)  # the embedded worker

    def run(self) -> None:
        pids, refreshed = self.worker_pids(), time.monotonic()
        while not self.stop_event.is_set():
            if time.monotonic() - refreshed > 1.0:
                pids, refreshed = self.worker_pids(), time.monotonic()
            self.api_peak = max(self.api_peak, load_service.rss_bytes(self.service.api_pid))
            self.worker_peak = max(self.worker_peak, sum(load_service.rss_bytes(p) for p in pids))
            self.stop_event.wait(self.period_s)


def cpu_of(service: load_service.Service, pids: list[int]) -> tuple[float, float, float]:
    """(API user, API system, workers user + system) CPU seconds so far."""
    api_user, api_sys = load_service.cpu_seconds(service.api_pid)
    return api_user, api_sys, sum(sum(load_service.cpu_seconds(p)) for p in pids)


def system_busy() -> tuple[float, float]:
    """(busy, total) CPU jiffies of the whole machine, from /proc/stat."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle, iowait
    return sum(fields) - idle, sum(fields)


# Set-up: an area, two small valid logs, a finished job to poll.

def _seed_log(path: Path, road_test_id: str) -> Path:
    from core.logs.contract import DriveLog, LogMetadata, Obstacle, ObstacleType, PerceptionFrame
    from core.logs.writer import write_log

    frames = [PerceptionFrame(1_700_000_000_000_000_000 + k * 100_000_000,
                              [Obstacle(f"car-{i}", ObstacleType.VEHICLE, 2.0 * i + (3.0 + i) * k * 0.1, 3.5 * i,
                                        0.0, 3.0 + i, 0.0, 4.5, 1.8) for i in range(4)])
              for k in range(120)]
    write_log(path, DriveLog(frames, LogMetadata(road_test_id=road_test_id, vehicle_id="v1", area=AREA)))
    return path


def _ok(r: httpx.Response, *codes: int) -> dict | list:
    if r.status_code not in codes:
        raise RuntimeError(f"{r.request.method} {r.request.url.path} → {r.status_code}: {r.text[:500]}")
    return r.json()


def _wait(check, timeout_s: float, what: str):  # noqa: ANN001, ANN202
    deadline = time.monotonic() + timeout_s
    while not (value := check()):
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.3)
    return value


def prepare(client: httpx.Client, tmp: Path) -> dict:
    area = _ok(client.post("/v1/areas", json={"name": AREA, "geofence": GEOFENCE, "origin_lat": 34.14,
                                              "origin_lon": -118.36}), 201)
    ids = []
    for name in ("seed-a", "seed-b"):
        path = _seed_log(tmp / f"{name}.mcap", name)
        ids.append(_ok(client.post(f"/v1/areas/{AREA}/logs", content=path.read_bytes(),
                                   params={"filename": path.name}), 201)["id"])

    def validated() -> list[dict] | None:
        rows = [_ok(client.get(f"/v1/areas/{AREA}/logs/{i}"), 200) for i in ids]
        return rows if all(r["status"] in ("valid", "rejected") for r in rows) else None

    rows = _wait(validated, 120, "the seed logs to be validated")
    if any(r["status"] != "valid" for r in rows):
        raise RuntimeError(f"a seed log was rejected: {[r['reason'] for r in rows]}")
    job = _ok(client.post(f"/v1/areas/{AREA}/jobs", json={"stages": ["validate"]}), 202)

    def finished() -> dict | None:
        row = _ok(client.get(f"/v1/jobs/{job['id']}"), 200)
        return row if row["state"] in ("succeeded", "failed", "cancelled") else None

    job = _wait(finished, 180, "the validate job to finish")
    return {"area_id": area["id"], "job_id": job["id"], "job_state": job["state"], "seed_log_ids": ids}


# Afterwards: every upload present, whole, and where it should be.

def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(4 * 1024 * 1024):
            digest.update(block)
    return digest.hexdigest()


def verify(client: httpx.Client, service: load_service.Service, area_id: str, records: list[dict]) -> dict:
    listed = {row["sha256"]: row for row in _ok(client.get(f"/v1/areas/{AREA}/logs"), 200)}
    problems: list[str] = []
    verified = 0
    for rec in records:
        found = _upload_problems(rec, listed.get(rec["sha256"]), service.storage_dir / "logs" / area_id)
        problems += [f"seed {rec['seed']}: {p}" for p in found]
        verified += not found
    spool = service.home / "spool" / "uploads"
    leftovers = sorted(p.name for p in spool.iterdir()) if spool.is_dir() else []
    if leftovers:
        problems.append(f"spool files left behind: {leftovers}")
    if len({r["sha256"] for r in records}) != len(records):
        problems.append("two uploads had the same body")
    statuses: dict[str, int] = {}
    for rec in records:
        if (row := listed.get(rec["sha256"])) is not None:
            statuses[row["status"]] = statuses.get(row["status"], 0) + 1
    return {"uploads": len(records), "verified": verified, "problems": problems, "ok": not problems,
            "log_statuses": statuses}


def _upload_problems(rec: dict, row: dict | None, blob_dir: Path) -> list[str]:
    """What is wrong with one upload: its answer, its listed log, its stored blob (by the client's sha256)."""
    sha = rec["sha256"]
    if rec["status"] != 201:
        return [f"upload answered {rec['status']}: {str(rec['body'])[:200]}"]
    found = []
    if rec["body"].get("sha256") != sha:
        found.append(f"the API answered sha256 {rec['body'].get('sha256')}, the client sent {sha}")
    if row is None:
        found.append(f"no log with sha256 {sha} in GET /v1/areas/{AREA}/logs")
    elif row["size_bytes"] != rec["bytes"] or row["id"] != rec["body"].get("id"):
        found.append(f"listed log {row['id']} has {row['size_bytes']} bytes, the client sent {rec['bytes']}")
    blob = blob_dir / f"{sha}.mcap"
    if not blob.is_file():
        found.append(f"no stored blob at {blob}")
    elif (on_disk := _file_sha256(blob)) != sha:
        found.append(f"the stored blob's sha256 is {on_disk}, the client sent {sha}")
    return found


# Server-side latency, from the API's own Prometheus histogram.

def _job_histogram(client: httpx.Client) -> dict[float, float]:
    text = client.get("/metrics").text
    buckets = {}
    for line in text.splitlines():
        if (line.startswith("fleetcast_http_request_duration_seconds_bucket{") and 'route="/v1/jobs/{job_id}"' in line
                and 'method="GET"' in line and 'status="200"' in line):
            le = line.split('le="', 1)[1].split('"', 1)[0]
            buckets[float("inf") if le == "+Inf" else float(le)] = float(line.rsplit(" ", 1)[1])
    return buckets


def _bucket_quantile(delta: dict[float, float], q: float) -> float | None:
    total = delta.get(float("inf"), 0.0)
    if not total:
        return None
    return next(le for le in sorted(delta) if delta[le] >= q * total)


def percentile(values: list[float], q: float) -> float:
    return float(np.quantile(np.asarray(values), q)) if values else float("nan")


def run(args: argparse.Namespace) -> dict:
    size = int(args.upload_mb * MB)
    with tempfile.TemporaryDirectory(prefix="fleetcast-load-", dir=args.tmp) as tmp_name:
        tmp = Path(tmp_name)
        with load_service.start(args.backend, tmp) as service, httpx.Client(
                base_url=service.url, headers={"Authorization": f"Bearer {service.key}"}, timeout=120) as client:
            setup = prepare(client, tmp)
            hist_before = _job_histogram(client)
            ctx = multiprocessing.get_context("spawn")
            parent, child = ctx.Pipe()
            uploader = ctx.Process(target=uploader_process, args=(service.url, service.key, AREA, args.uploads,
                                                                  size, args.seconds, args.once,
                                                                  args.upload_rate_mb_s, child))
            uploader.start()
            if not parent.poll(120):
                raise RuntimeError("the uploader process did not start")
            parent.recv()
            sampler = MemorySampler(service)
            worker_pids = sampler.worker_pids()
            api_rss_before = load_service.rss_bytes(service.api_pid)
            sampler.start()
            cpu_before, sys_before = cpu_of(service, worker_pids), system_busy()
            start_at = time.monotonic() + 0.5
            parent.send(start_at)
            polled = asyncio.run(poll_phase(service.url, service.key, setup["job_id"], args.pollers, start_at,
                                            args.seconds, args.poll_interval_s))
            uploaded = parent.recv()
            uploader.join()
            sampler.stop_event.set()
            sampler.join()
            cpu_after, sys_after = cpu_of(service, sampler.worker_pids()), system_busy()
            api_hwm = load_service.peak_rss_bytes(service.api_pid)
            hist_after = _job_histogram(client)
            checks = verify(client, service, setup["area_id"], uploaded["records"])
        # What the service said, kept only when something failed (the temporary directory goes next).
        logs = {p.name: re.sub(r"fck_\w+", "fck_…", p.read_text(errors="replace")[-3000:])
                for p in sorted(tmp.glob("*.log"))} if polled["failures"] or checks["problems"] else {}
    records = uploaded["records"]
    ok_records = [r for r in records if r["status"] == 201]
    upload_wall_s = (max(r["ended"] for r in records) - min(r["started"] for r in records)) if records else 0.0
    lat = polled["latencies_s"]
    delta = {le: hist_after.get(le, 0.0) - hist_before.get(le, 0.0) for le in hist_after}
    busy = (sys_after[0] - sys_before[0]) / max(1, sys_after[1] - sys_before[1])
    p99 = percentile(lat, 0.99)  # nan without pollers: never "met"
    throughput = sum(r["bytes"] for r in ok_records) / MB / upload_wall_s if upload_wall_s else 0.0
    api_peak = max(sampler.api_peak, api_hwm)
    rss_growth = api_peak - api_rss_before
    served = delta.get(float("inf"), 0.0)
    return {
        "machine": describe(),
        "backend": args.backend,
        "service": service.description,
        "config": {"seconds": args.seconds, "pollers": args.pollers, "poll_interval_s": args.poll_interval_s,
                   "uploads": args.uploads, "upload_mb": args.upload_mb, "once": args.once,
                   "upload_rate_mb_s": args.upload_rate_mb_s,
                   "polled": f"GET /v1/jobs/{{id}} of a finished validate job ({setup['job_state']})"},
        "poll": {
            "requests": len(lat), "failures": len(polled["failures"]), "failure_examples": polled["failures"][:5],
            "per_s": len(lat) / args.seconds, "p50_ms": 1000 * percentile(lat, 0.5), "p99_ms": 1000 * p99,
            "max_ms": 1000 * max(lat, default=float("nan")),
            "client_loop_lag_p99_ms": 1000 * percentile(polled["loop_lag_s"], 0.99),
            # The API's own histogram (RequestTimer): bucket bounds, not exact quantiles.
            "server_p50_le_ms": _ms(_bucket_quantile(delta, 0.5)),
            "server_p99_le_ms": _ms(_bucket_quantile(delta, 0.99)),
            "server_share_within_100ms": delta.get(0.1, 0.0) / served if served else None,
        },
        "upload": {
            "uploads": len(records), "succeeded": len(ok_records), "bytes": sum(r["bytes"] for r in ok_records),
            "wall_s": upload_wall_s, "throughput_mb_s": throughput,
            "per_upload_mb_s": [round(r["bytes"] / MB / (r["ended"] - r["started"]), 1) for r in ok_records],
            "records": [{"uploader": r["uploader"], "seed": r["seed"], "bytes": r["bytes"], "status": r["status"],
                         "client_sha256": r["sha256"],
                         "server_sha256": r["body"].get("sha256") if isinstance(r["body"], dict) else None,
                         "log_id": r["body"].get("id") if isinstance(r["body"], dict) else None,
                         "seconds": r["ended"] - r["started"]} for r in records],
        },
        "memory": {"api_rss_before_mib": api_rss_before / 2**20, "api_peak_rss_mib": api_peak / 2**20,
                   "api_rss_growth_mib": rss_growth / 2**20, "worker_peak_rss_mib": sampler.worker_peak / 2**20,
                   "uploader_client_peak_rss_mib": uploaded["max_rss_bytes"] / 2**20},
        "cpu_s": {"api_user": cpu_after[0] - cpu_before[0], "api_system": cpu_after[1] - cpu_before[1],
                  "worker": cpu_after[2] - cpu_before[2],
                  "uploader_client": uploaded["cpu_s"], "machine_busy_share": busy},
        "checks": checks,
        "service_log_tails": logs,
        "targets": {
            "poll_p99_under_100ms": p99 < TARGET_POLL_P99_S,
            "upload_at_least_100mb_s": throughput >= TARGET_UPLOAD_MB_S,
            # A body buffered whole would add at least one upload's size to the API's resident set.
            "api_rss_bounded": rss_growth < size,
            "all_uploads_present_with_sha256": checks["ok"] and len(ok_records) == len(records),
        },
    }


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else 1000 * seconds


def summary(result: dict) -> str:
    p, u, m, c, t = result["poll"], result["upload"], result["memory"], result["cpu_s"], result["targets"]
    cfg = result["config"]
    pace = f"paced to {cfg['upload_rate_mb_s']:g} MB/s in all" if cfg["upload_rate_mb_s"] else "unpaced"

    def mark(ok: bool) -> str:
        return "met" if ok else "MISSED"

    server = (f"server histogram: p50 ≤ {p['server_p50_le_ms']:g} ms, p99 ≤ {p['server_p99_le_ms']:g} ms, "
              f"{100 * p['server_share_within_100ms']:.1f}% within 100 ms" if p["server_p99_le_ms"] else "no histogram")
    lines = [
        f"machine: {result['machine']}",
        f"backend: {result['backend']}: {result['service']}",
        f"load: {cfg['seconds']} s, {cfg['pollers']} pollers (interval {cfg['poll_interval_s']} s) on {cfg['polled']}, "
        f"{cfg['uploads']} uploaders of {cfg['upload_mb']} MB bodies ({'one each' if cfg['once'] else 'repeated'}, "
        f"{pace})",
        f"poll: {p['requests']} requests ({p['per_s']:.0f}/s), {p['failures']} failed; p50 {p['p50_ms']:.1f} ms, "
        f"p99 {p['p99_ms']:.1f} ms, max {p['max_ms']:.0f} ms  [target p99 < 100 ms: {mark(t['poll_p99_under_100ms'])}]",
        f"      {server}; client loop lag p99 {p['client_loop_lag_p99_ms']:.1f} ms",
        f"upload: {u['succeeded']}/{u['uploads']} uploads, {u['bytes'] / MB:,.0f} MB in {u['wall_s']:.1f} s = "
        f"{u['throughput_mb_s']:.1f} MB/s  [target ≥ 100 MB/s: {mark(t['upload_at_least_100mb_s'])}]",
        f"memory: API RSS {m['api_rss_before_mib']:.0f} MiB before, peak {m['api_peak_rss_mib']:.0f} MiB "
        f"(+{m['api_rss_growth_mib']:.0f} MiB) [bounded: {mark(t['api_rss_bounded'])}]; worker peak "
        f"{m['worker_peak_rss_mib']:.0f} MiB; uploading client {m['uploader_client_peak_rss_mib']:.0f} MiB",
        f"cpu: API {c['api_user']:.1f} s user + {c['api_system']:.1f} s system, worker {c['worker']:.1f} s, "
        f"uploading client {c['uploader_client']:.1f} s; machine {100 * c['machine_busy_share']:.0f}% busy",
        f"checks: {result['checks']['verified']}/{result['checks']['uploads']} uploads listed with the client's "
        f"sha256 and size, blob sha256 verified on disk; log statuses {result['checks']['log_statuses']}  "
        f"[{mark(t['all_uploads_present_with_sha256'])}]",
    ]
    lines += [f"  problem: {x}" for x in result["checks"]["problems"]]
    lines += [f"  poll failure: {x}" for x in p["failure_examples"]]
    lines += [f"--- {name} (tail)\n{text}" for name, text in result["service_log_tails"].items()]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--backend", choices=["embedded", "production"], default="embedded")
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--pollers", type=int, default=50)
    parser.add_argument("--poll-interval-s", type=float, default=0.5,
                        help="Wait after each answer (FleetcastClient.follow_job: 0.5 s); 0: back to back")
    parser.add_argument("--uploads", type=int, default=5, help="Concurrent uploaders")
    parser.add_argument("--upload-mb", type=float, default=200.0, help="Size of each body, in 10^6 bytes")
    parser.add_argument("--once", action="store_true", help="One body per uploader instead of repeating")
    parser.add_argument("--upload-rate-mb-s", type=float, default=0.0,
                        help="Pace the uploaders to this total rate (0: as fast as they can)")
    parser.add_argument("--tmp", type=Path, default=None, help="Where the service's home goes (default: the "
                        "system temporary directory)")
    parser.add_argument("--json", type=Path, default=None, help="Also write the result as JSON")
    args = parser.parse_args()
    result = run(args)
    print(summary(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    sys.exit(0 if result["checks"]["ok"] else 1)


if __name__ == "__main__":
    main()
