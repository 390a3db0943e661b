"""What the load benchmark (bench/load.py) reads besides the clients' own timings: resident memory
sampled while the load runs, CPU time of the service and of the whole machine, percentiles, and the
API's own latency histogram from /metrics."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import httpx
import load_service
import numpy as np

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
        if self.service.api_children_serve:
            return pids  # the API's children are API processes, counted with the API
        return pids + load_service.descendants(self.service.api_pid)  # the embedded worker

    def run(self) -> None:
        pids, refreshed = self.worker_pids(), time.monotonic()
        while not self.stop_event.is_set():
            if time.monotonic() - refreshed > 1.0:
                pids, refreshed = self.worker_pids(), time.monotonic()
            self.api_peak = max(self.api_peak, sum(load_service.rss_bytes(p) for p in self.service.api_pids()))
            self.worker_peak = max(self.worker_peak, sum(load_service.rss_bytes(p) for p in pids))
            self.stop_event.wait(self.period_s)


def cpu_of(service: load_service.Service, pids: list[int]) -> tuple[float, float, float]:
    """(API user, API system, workers user + system) CPU seconds so far."""
    times = [load_service.cpu_seconds(p) for p in service.api_pids()]
    return sum(t[0] for t in times), sum(t[1] for t in times), sum(sum(load_service.cpu_seconds(p)) for p in pids)


def system_busy() -> tuple[float, float]:
    """(busy, total) CPU jiffies of the whole machine, from /proc/stat."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle, iowait
    return sum(fields) - idle, sum(fields)

# Server-side latency, from the API's own Prometheus histogram.

def job_histogram(client: httpx.Client) -> dict[float, float]:
    text = client.get("/metrics").text
    buckets = {}
    for line in text.splitlines():
        if (line.startswith("fleetcast_http_request_duration_seconds_bucket{") and 'route="/v1/jobs/{job_id}"' in line
                and 'method="GET"' in line and 'status="200"' in line):
            le = line.split('le="', 1)[1].split('"', 1)[0]
            buckets[float("inf") if le == "+Inf" else float(le)] = float(line.rsplit(" ", 1)[1])
    return buckets


def bucket_quantile(delta: dict[float, float], q: float) -> float | None:
    total = delta.get(float("inf"), 0.0)
    if not total:
        return None
    return next(le for le in sorted(delta) if delta[le] >= q * total)


def percentile(values: list[float], q: float) -> float:
    return float(np.quantile(np.asarray(values), q)) if values else float("nan")
