"""The API under load: status pollers and large streamed uploads at once, on a service started here.

    .venv/bin/python bench/load.py --backend embedded|production [--seconds 60] [--pollers 50]
        [--uploads 5] [--upload-mb 200] [--poll-interval-s 0.5] [--once] [--upload-rate-mb-s 0]
        [--ingest-mb-per-s R] [--tmp DIR] [--json OUT.json]

For `--seconds`, `--pollers` clients poll `GET /v1/jobs/{id}` (a finished two-log `validate` job set
up first) and `--uploads` clients each stream `--upload-mb` MB bodies to `POST /v1/areas/{area}/logs`,
starting a new body with a new seed until the time is up (or exactly one each with `--once`), as
fast as they can unless `--upload-rate-mb-s` paces them; the service reads them at most at its ingest
budget (`FLEETCAST_INGEST_MB_PER_S`, 125 MB/s unless `--ingest-mb-per-s` sets it). A poller waits
`--poll-interval-s` after each answer, as `FleetcastClient.follow_job` does; 0 polls back to back.
The bodies are seeded random bytes made chunk by chunk, so neither side holds one whole; they are not
MCAP, so the worker rejects each on its first 8 bytes (a cheap read, no decode).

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
import json
import multiprocessing
import re
import sys
import tempfile
import time
from pathlib import Path

import httpx
import load_service
from load_checks import AREA, prepare, verify
from load_clients import MB, poll_phase, uploader_process
from load_measure import MemorySampler, bucket_quantile, cpu_of, job_histogram, percentile, system_busy
from load_report import summary
from machine import describe

TARGET_POLL_P99_S = 0.100
TARGET_UPLOAD_MB_S = 100.0


def run(args: argparse.Namespace) -> dict:
    size = int(args.upload_mb * MB)
    with tempfile.TemporaryDirectory(prefix="fleetcast-load-", dir=args.tmp) as tmp_name:
        tmp = Path(tmp_name)
        settings = {} if args.ingest_mb_per_s is None else {"FLEETCAST_INGEST_MB_PER_S": str(args.ingest_mb_per_s)}
        with load_service.start(args.backend, tmp, args.api_processes, settings) as service, httpx.Client(
                base_url=service.url, headers={"Authorization": f"Bearer {service.key}"}, timeout=120) as client:
            setup = prepare(client, tmp)
            hist_before = job_histogram(client)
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
            api_rss_before = sum(load_service.rss_bytes(p) for p in service.api_pids())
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
            api_hwm = sum(load_service.peak_rss_bytes(p) for p in service.api_pids())
            hist_after = job_histogram(client)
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
                   "upload_rate_mb_s": args.upload_rate_mb_s, "ingest_mb_per_s": args.ingest_mb_per_s,
                   "polled": f"GET /v1/jobs/{{id}} of a finished validate job ({setup['job_state']})"},
        "poll": {
            "requests": len(lat), "failures": len(polled["failures"]), "failure_examples": polled["failures"][:5],
            "per_s": len(lat) / args.seconds, "p50_ms": 1000 * percentile(lat, 0.5), "p99_ms": 1000 * p99,
            "max_ms": 1000 * max(lat, default=float("nan")),
            "client_loop_lag_p99_ms": 1000 * percentile(polled["loop_lag_s"], 0.99),
            # The API's own histogram (RequestTimer): bucket bounds, not exact quantiles.
            "server_p50_le_ms": _ms(bucket_quantile(delta, 0.5)),
            "server_p99_le_ms": _ms(bucket_quantile(delta, 0.99)),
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--backend", choices=["embedded", "production"], default="embedded")
    parser.add_argument("--api-processes", type=int, default=1,
                        help="production: API processes (`fleetcast serve --api-processes`); their RSS is summed")
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--pollers", type=int, default=50)
    parser.add_argument("--poll-interval-s", type=float, default=0.5,
                        help="Wait after each answer (FleetcastClient.follow_job: 0.5 s); 0: back to back")
    parser.add_argument("--uploads", type=int, default=5, help="Concurrent uploaders")
    parser.add_argument("--upload-mb", type=float, default=200.0, help="Size of each body, in 10^6 bytes")
    parser.add_argument("--once", action="store_true", help="One body per uploader instead of repeating")
    parser.add_argument("--upload-rate-mb-s", type=float, default=0.0,
                        help="Pace the uploaders to this total rate (0: as fast as they can)")
    parser.add_argument("--ingest-mb-per-s", type=float, default=None,
                        help="The service's FLEETCAST_INGEST_MB_PER_S (default: the product default, 125; 0: off)")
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
