"""A bounded soak (issue 19): mixed uploads, polls, jobs and pulls against a fresh service, with the API's
resident memory, CPU, open files and SQLite WAL size sampled every --sample-s.

    .venv/bin/python bench/soak.py [--backend embedded|production] [--minutes 10] [--sample-s 10] --out DIR

The load, all at once, for --minutes:
- uploads: a fresh small log every 2 s, alternating the single request and tus (resumable) paths, each
  followed (by id) until it is validated;
- polls: the area and the first page of its valid logs (`limit=50`), every 100 ms;
- jobs: a constant-velocity job on the newest six valid logs, one after the other;
- pulls: the newest bundle's archive (`bundles?limit=1`), every 15 s once there is one.
Every read is bounded, as the API's paged lists are (api/pagination.py): a soak whose clients read the
whole of an ever-growing list measures that list, not the service (docs/benchmarks.md, "Soak").

Writes DIR/soak-<backend>.json (every sample, the outcome counts, and the slope of RSS and CPU over the
last 5 minutes with its standard error) and DIR/soak-<backend>.png (the trend plots).

With --tracemalloc the API process traces its allocations (bench/memtrace/sitecustomize.py), and
DIR/soak-<backend>-tracemalloc.txt lists what grew most between the start of the last 5 minutes and the
end, by source line. Tracing slows the API, so such a run explains memory; its figures are not the service's.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path

import httpx
import load_service
import numpy as np
from load_measure import percentile
from machine import describe

from api.cli.client import FleetcastClient
from api.cli.demo import DEMO_GEOFENCE, DEMO_ORIGIN
from api.cli.resumable_client import ResumableUploader, file_sha256
from core.logs.writer import write_log
from core.sim import simulate


class Load:
    def __init__(self, svc: load_service.Service, tmp: Path, stop: threading.Event) -> None:
        self.svc, self.tmp, self.stop = svc, tmp, stop
        self.counts = {"uploads": 0, "uploads_valid": 0, "uploads_failed": 0, "jobs": 0, "jobs_succeeded": 0,
                       "pulls": 0, "polls": 0, "errors": 0}
        self.poll_s: list[float] = []
        self.valid: list[str] = []  # log ids, in the order they were validated
        self.errors: list[str] = []

    def client(self) -> FleetcastClient:
        return FleetcastClient(self.svc.url, self.svc.key, timeout_s=120)

    def _guard(self, fn) -> None:  # noqa: ANN001 - a loop body
        while not self.stop.is_set():
            try:
                fn()
            except Exception as e:  # noqa: BLE001 - counted and reported, the soak goes on
                self.counts["errors"] += 1
                self.errors.append(f"{type(e).__name__}: {e}"[:300])
                self.stop.wait(1.0)

    def uploads(self) -> None:
        c, n = self.client(), iter(range(10**9))
        uploader = ResumableUploader(c, part_bytes=64 * 1024)

        def one() -> None:
            i = next(n)
            path = self.tmp / f"soak-{i}.mcap"
            write_log(path, simulate(1000 + i, duration_s=20.0, n_vehicles=6, n_pedestrians=2))
            if i % 2:
                log_id = uploader.tus("soak", path, file_sha256(path)).log_id
            else:
                log_id = c.upload_log("soak", path)["id"]
            path.unlink()
            self.counts["uploads"] += 1
            (row,) = c.wait_logs("soak", [log_id], timeout_s=120)
            self.counts["uploads_valid" if row["status"] == "valid" else "uploads_failed"] += 1
            if row["status"] == "valid":
                self.valid.append(log_id)
            self.stop.wait(2.0)

        self._guard(one)

    def polls(self) -> None:
        http = httpx.Client(base_url=self.svc.url, headers={"Authorization": f"Bearer {self.svc.key}"}, timeout=30)

        def one() -> None:
            for path in ("/v1/areas/soak", "/v1/areas/soak/logs?status=valid&limit=50"):
                t = time.perf_counter()
                http.get(path).raise_for_status()
                self.poll_s.append(time.perf_counter() - t)
                self.counts["polls"] += 1
            self.stop.wait(0.1)

        self._guard(one)

    def jobs(self) -> None:
        c = self.client()

        def one() -> None:
            valid = list(self.valid)
            if len(valid) < 2:
                self.stop.wait(2.0)
                return
            job = c.post("/v1/areas/soak/jobs", {"log_ids": valid[-6:], "eval_log_ids": valid[-1:],
                                                 "models": ["constant_velocity"]})
            self.counts["jobs"] += 1
            while not self.stop.is_set():
                state = c.job(job["id"])["state"]
                if state in ("succeeded", "failed", "cancelled"):
                    self.counts["jobs_succeeded"] += state == "succeeded"
                    if state != "succeeded":
                        self.errors.append(f"job {job['id']} {state}")
                    return
                self.stop.wait(1.0)

        self._guard(one)

    def pulls(self) -> None:
        c = self.client()

        def one() -> None:
            bundles = c.get("/v1/areas/soak/bundles", params={"limit": 1})
            if bundles:
                c._check(c.http.get(f"/v1/bundles/{bundles[0]['id']}/archive"), ok=(200,))
                self.counts["pulls"] += 1
            self.stop.wait(15.0)

        self._guard(one)


def sample(svc: load_service.Service, last_cpu: float, last_t: float) -> tuple[dict, float, float]:
    pids = svc.api_pids()
    cpu = sum(sum(load_service.cpu_seconds(p)) for p in pids)
    now = time.monotonic()
    fds = 0
    for p in pids:
        try:
            fds += len(list(Path(f"/proc/{p}/fd").iterdir()))
        except OSError:
            pass
    wal = svc.home / "fleetcast.db-wal"
    row = {"t_s": now, "api_rss_mib": sum(load_service.rss_bytes(p) for p in pids) / 2**20,
           "api_cpu_share": (cpu - last_cpu) / max(now - last_t, 1e-9), "open_files": fds,
           "wal_mib": wal.stat().st_size / 2**20 if wal.exists() else 0.0}
    return row, cpu, now


def slope(ts: np.ndarray, ys: np.ndarray) -> dict:
    """Least-squares slope per minute, its standard error, and the mean, over the samples given."""
    if len(ts) < 3:
        return {"per_min": None, "stderr_per_min": None, "mean": float(ys.mean()) if len(ys) else None}
    x = (ts - ts[0]) / 60.0
    a, b = np.polyfit(x, ys, 1)
    resid = ys - (a * x + b)
    se = float(np.sqrt(resid.var(ddof=2) / ((x - x.mean()) ** 2).sum()))
    return {"per_min": float(a), "stderr_per_min": se, "mean": float(ys.mean())}


def plot(samples: list[dict], out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([s["t_s"] for s in samples]) - samples[0]["t_s"]
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    for ax, key, label in zip(axes, ("api_rss_mib", "api_cpu_share", "open_files", "wal_mib"),
                              ("API RSS (MiB)", "API CPU (cores)", "API open files", "SQLite WAL (MiB)"), strict=True):
        ax.plot(t / 60.0, [s[key] for s in samples], marker=".")
        ax.set_ylabel(label)
        ax.axvspan(max(0.0, t[-1] / 60.0 - 5.0), t[-1] / 60.0, color="0.9")  # the window the slopes use
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("minutes (shaded: the last 5, where the slopes are taken)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--backend", choices=("embedded", "production"), default="embedded")
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--sample-s", type=float, default=10.0)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--tracemalloc", action="store_true", help="Name what the API's memory grows by")
    parser.add_argument("--sqlite-cache-kib", type=int, default=None,
                        help="Cap the API's SQLite page caches (SQLite's default: 2,000 KiB a connection)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    trace_dir = args.out / f"tracemalloc-{args.backend}"
    if args.tracemalloc:
        trace_dir.mkdir(exist_ok=True)
        os.environ["BENCH_TRACEMALLOC_DIR"] = str(trace_dir)
    if args.sqlite_cache_kib is not None:
        os.environ["BENCH_SQLITE_CACHE_KIB"] = str(args.sqlite_cache_kib)
    if args.tracemalloc or args.sqlite_cache_kib is not None:
        os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(Path(__file__).parent / "memtrace"),
                                                                 os.environ.get("PYTHONPATH")]))
    print(f"machine: {describe()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="fleetcast-soak-") as tmp, \
            load_service.start(args.backend, Path(tmp)) as svc:
        c = FleetcastClient(svc.url, svc.key)
        c.post("/v1/areas", {"name": "soak", "geofence": DEMO_GEOFENCE, "origin_lat": DEMO_ORIGIN[0],
                             "origin_lon": DEMO_ORIGIN[1]})
        stop = threading.Event()
        load = Load(svc, Path(tmp), stop)
        threads = [threading.Thread(target=f, daemon=True) for f in (load.uploads, load.polls, load.jobs, load.pulls)]
        for th in threads:
            th.start()
        _, cpu, last = sample(svc, 0.0, time.monotonic())
        samples: list[dict] = []
        end = time.monotonic() + args.minutes * 60
        traced_tail = False
        while time.monotonic() < end:
            time.sleep(args.sample_s)
            row, cpu, last = sample(svc, cpu, last)
            samples.append(row)
            print(json.dumps({k: round(v, 3) for k, v in row.items()} | {"counts": dict(load.counts)}), flush=True)
            if args.tracemalloc and not traced_tail and end - time.monotonic() <= 300.0:
                traced_tail = _dump_snapshots(svc)
        if args.tracemalloc:
            _dump_snapshots(svc)
        stop.set()
        for th in threads:
            th.join(180)
        remaining = c.logs("soak")
    t = np.array([s["t_s"] for s in samples])
    tail = t >= t[-1] - 300.0
    result = {"backend": svc.description, "minutes": args.minutes, "counts": load.counts,
              "logs_not_decided": sum(r["status"] not in ("valid", "rejected") for r in remaining),
              "poll_p50_ms": percentile(load.poll_s, 0.5) * 1e3, "poll_p99_ms": percentile(load.poll_s, 0.99) * 1e3,
              "last_5_min": {k: slope(t[tail], np.array([s[k] for s in samples])[tail])
                             for k in ("api_rss_mib", "api_cpu_share", "open_files", "wal_mib")},
              "errors": load.errors[:20], "samples": samples}
    stem = args.out / f"soak-{args.backend}"
    stem.with_suffix(".json").write_text(json.dumps(result, indent=1))
    plot(samples, stem.with_suffix(".png"), f"soak, {args.backend}: {svc.description[:90]}")
    print(json.dumps({k: v for k, v in result.items() if k != "samples"}, indent=1))
    if args.tracemalloc:
        growth = _snapshot_growth(trace_dir)
        (args.out / f"soak-{args.backend}-tracemalloc.txt").write_text(growth)
        print(growth)


def _dump_snapshots(svc: load_service.Service) -> bool:
    for pid in svc.api_pids():
        os.kill(pid, signal.SIGUSR2)
    time.sleep(15.0)  # a snapshot of a large heap takes seconds to write
    return True


def _snapshot_growth(trace_dir: Path, top: int = 25) -> str:
    """What grew between each API process's first and last snapshot, by source line."""
    lines = []
    for first in sorted(trace_dir.glob("*-1.snap")):
        pid = first.name.split("-")[0]
        last = max(trace_dir.glob(f"{pid}-*.snap"), key=lambda p: int(p.stem.split("-")[1]))
        if last == first:
            continue
        diff = tracemalloc.Snapshot.load(str(last)).compare_to(tracemalloc.Snapshot.load(str(first)), "lineno")
        lines.append(f"API process {pid}: total {sum(d.size_diff for d in diff) / 2**20:+.2f} MiB traced, "
                     f"from {first.name} to {last.name}; the lines that grew most:")
        lines += [f"  {d.size_diff / 1024:+9.1f} KiB {d.count_diff:+7d} blocks  {d.traceback[0]}"
                  for d in diff[:top]]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
