"""Hostile map uploads against a running service: the API's memory, and another client's latency, while
they are processed.

    .venv/bin/python bench/map_bomb.py [--backend embedded|production] [--repeat 2] [--json OUT.json]

Starts a service from nothing (bench/load_service.py), creates an area, and while one client polls
`GET /v1/areas` back to back (20 ms apart) another uploads, `--repeat` times each:
- the element bomb: 39 KB of gzip that expands to 40 MiB of empty elements under <commonRoad>, about ten
  million elements;
- a node flood: a 60 MB Lanelet2 file of 2.1 million bare nodes.

Each upload is followed until its map version is decided (a refusal of the upload itself counts as its
decision). Reported: the API process's resident memory before (after a warm-up), its peak while the
maps were processed (sampled every 20 ms) and after; the poller's latency p50/p99/max over the whole
window; each upload's time to answer and to be decided, with the reason. Targets (issue 17): the API
within +50 MiB of its baseline, the poller's p99 under 100 ms. Figures go to docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import gzip
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import load_service
import numpy as np
from load_checks import GEOFENCE
from machine import describe

MiB = 1 << 20
TARGET_RSS_GROWTH_MIB = 50
TARGET_P99_S = 0.100
AREA = "bomb"


def element_bomb() -> bytes:
    return gzip.compress(b"<commonRoad>" + b"<a/>" * (10 * MiB) + b"</commonRoad>", 9)


def node_flood(nodes: int = 2_100_000) -> bytes:
    return b"<osm>" + b"<node id='1' lat='0' lon='0'/>" * nodes + b"</osm>"


class Poller(threading.Thread):
    """GET /v1/areas back to back, 20 ms apart, recording each answer's latency."""

    def __init__(self, url: str, key: str) -> None:
        super().__init__(daemon=True)
        self.client = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=60)
        self.latencies: list[float] = []
        self.errors = 0
        self.stop_event = threading.Event()

    def run(self) -> None:
        while not self.stop_event.is_set():
            start = time.perf_counter()
            ok = self.client.get("/v1/areas").status_code == 200
            self.latencies.append(time.perf_counter() - start)
            self.errors += not ok
            self.stop_event.wait(0.02)


class RssSampler(threading.Thread):
    def __init__(self, pids: list[int]) -> None:
        super().__init__(daemon=True)
        self.pids, self.peak, self.stop_event = pids, 0, threading.Event()

    def run(self) -> None:
        while not self.stop_event.is_set():
            self.peak = max(self.peak, sum(load_service.rss_bytes(p) for p in self.pids))
            self.stop_event.wait(0.02)


def _upload(client: httpx.Client, name: str, body: bytes) -> dict:
    start = time.perf_counter()
    r = client.put(f"/v1/areas/{AREA}/map", content=body)
    answered = time.perf_counter() - start
    if r.status_code not in (200, 202):  # refused at upload: that is its decision
        return {"input": name, "bytes": len(body), "answer_s": round(answered, 3), "decided_s": round(answered, 3),
                "status": f"HTTP {r.status_code}", "reason": r.json().get("message", r.text)[:200]}
    version = r.json()["version"]
    while (row := client.get(f"/v1/areas/{AREA}/maps/{version}").json())["status"] not in ("valid", "rejected"):
        time.sleep(0.1)
    return {"input": name, "bytes": len(body), "answer_s": round(answered, 3),
            "decided_s": round(time.perf_counter() - start, 3), "status": row["status"], "reason": row["reason"]}


def run(args: argparse.Namespace) -> dict:
    inputs = [("element bomb (gzip CommonRoad)", element_bomb()), ("node flood (Lanelet2)", node_flood())]
    with tempfile.TemporaryDirectory(prefix="fleetcast-bomb-") as tmp, \
            load_service.start(args.backend, Path(tmp)) as service, \
            httpx.Client(base_url=service.url, headers={"Authorization": f"Bearer {service.key}"},
                         timeout=600) as client:
        r = client.post("/v1/areas", json={"name": AREA, "geofence": GEOFENCE, "origin_lat": 34.14,
                                           "origin_lon": -118.36})
        r.raise_for_status()
        for _ in range(50):  # warm the route, the pool and the allocator before the baseline
            client.get("/v1/areas").raise_for_status()
        api = service.api_pids()
        time.sleep(1.0)
        baseline = sum(load_service.rss_bytes(p) for p in api)
        poller, sampler = Poller(service.url, service.key), RssSampler(api)
        poller.start()
        sampler.start()
        uploads = [_upload(client, name, body) for _ in range(args.repeat) for name, body in inputs]
        time.sleep(1.0)
        poller.stop_event.set()
        sampler.stop_event.set()
        poller.join()
        sampler.join()
        after = sum(load_service.rss_bytes(p) for p in api)
    lat = np.array(poller.latencies)
    result = {
        "machine": describe(), "backend": service.description,
        "api_rss_mib": {"baseline": round(baseline / MiB, 1), "peak": round(sampler.peak / MiB, 1),
                        "after": round(after / MiB, 1), "growth_peak": round((sampler.peak - baseline) / MiB, 1)},
        "poll": {"n": len(lat), "errors": poller.errors, "p50_ms": round(float(np.percentile(lat, 50)) * 1e3, 1),
                 "p99_ms": round(float(np.percentile(lat, 99)) * 1e3, 1), "max_ms": round(float(lat.max()) * 1e3, 1)},
        "uploads": uploads,
    }
    result["targets_met"] = {"rss_growth": result["api_rss_mib"]["growth_peak"] <= TARGET_RSS_GROWTH_MIB,
                             "poll_p99": result["poll"]["p99_ms"] < TARGET_P99_S * 1e3}
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--backend", choices=("embedded", "production"), default="embedded")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    result = run(args)
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text)
    sys.exit(0 if all(result["targets_met"].values()) else 1)


if __name__ == "__main__":
    main()
