"""Does a second worker finish a multi-log job faster? The per-log stages (annotate, extract) fan out
as one task per log; this runs the same job with 1 and with 2 workers and reports stage wall times.

    .venv/bin/python bench/worker_scaling.py [--backend production|embedded] [--logs-per-area N]

production: Postgres (127.0.0.1:5432, a throwaway database) + Redis (127.0.0.1:6379 db 12) + local
storage; embedded: SQLite + Celery over SQLite. Data: NGSIM Lankershim-2 (15 real logs) from
../shared/data/ngsim, imported with the CommonRoad importer.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

from machine import describe

from api.cli.client import FleetcastClient
from api.cli.demo import free_port, wait_ready
from core.models.registry import BASELINES

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "api.cli.main"]


def _env(home: Path, backend: str, db: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env["FLEETCAST_HOME_DIR"] = str(home)
    if backend == "production":
        env["FLEETCAST_DATABASE_URL"] = f"postgresql+psycopg2://postgres@127.0.0.1:5432/{db}"
        env["FLEETCAST_BROKER_URL"] = env["FLEETCAST_RESULT_BACKEND"] = "redis://127.0.0.1:6379/12"
    return env


def _spawn(cmd: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=open(log, "wb"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)


def run_once(workers: int, backend: str, logs: list[Path], map_path: Path, tmp: Path) -> dict[str, float]:
    db = f"fleetcast_bench_{uuid.uuid4().hex[:8]}"
    if backend == "production":
        import redis
        import sqlalchemy as sa

        with sa.create_engine("postgresql+psycopg2://postgres@127.0.0.1:5432/postgres",
                              isolation_level="AUTOCOMMIT").connect() as c:
            c.execute(sa.text(f'CREATE DATABASE "{db}"'))
        redis.Redis.from_url("redis://127.0.0.1:6379/12").flushdb()
    home = tmp / f"home-{workers}-{backend}"
    env = _env(home, backend, db)
    subprocess.run([*CLI, "migrate"], env=env, cwd=ROOT, check=True, capture_output=True)
    key = subprocess.run([*CLI, "keys", "create", "--role", "admin", "--areas", "*"], env=env, cwd=ROOT,
                         check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1]
    port = free_port()
    procs = [_spawn([*CLI, "serve", "--port", str(port), "--no-worker", "--no-migrate"], env, tmp / "api.log")]
    # BENCH_WORKER_LOGLEVEL=info and BENCH_LOG_DIR=... keep the workers' task logs to see who ran what.
    level = os.environ.get("BENCH_WORKER_LOGLEVEL", "warning")
    log_dir = Path(os.environ.get("BENCH_LOG_DIR", tmp))
    for i in range(workers):
        procs.append(_spawn([*CLI, "worker", "--queues", "cpu,gpu", "--loglevel", level], env,
                            log_dir / f"worker{workers}-{i}.log"))
    try:
        url = f"http://127.0.0.1:{port}"
        wait_ready(url, procs[0])
        c = FleetcastClient(url, key)
        c.ensure_area("bench", [[0, 0], [0.01, 0], [0.01, 0.01]], (0.005, 0.005))
        c.upload_map("bench", map_path)
        ids = [c.upload_log("bench", p)["id"] for p in logs]
        c.wait_logs("bench", ids)
        time.sleep(1.0)  # let every worker finish starting before the clock runs
        t0 = time.perf_counter()
        job = c.follow_job(c.start_job("bench", eval_log_ids=ids[-2:], models=list(BASELINES))["id"], poll_s=0.2)
        total = time.perf_counter() - t0
        assert job["state"] == "succeeded", job
        out = {st["name"]: st["duration_s"] for st in job["stages"]}
        out["job_total"] = total
        return out
    finally:
        _stop(procs)
        if backend == "production":
            import sqlalchemy as sa

            with sa.create_engine("postgresql+psycopg2://postgres@127.0.0.1:5432/postgres",
                                  isolation_level="AUTOCOMMIT").connect() as c:
                c.execute(sa.text(f'DROP DATABASE IF EXISTS "{db}" WITH (FORCE)'))


def main() -> None:
    from core.importers.commonroad_scenarios import import_commonroad

    parser = argparse.ArgumentParser()
    parser.add_argument("--backend", choices=["production", "embedded"], default="production")
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared/data/ngsim")
    parser.add_argument("--source", choices=["ngsim", "sim"], default="ngsim",
                        help="ngsim: the 15 real Lankershim-2 logs; sim: --sim-logs simulated logs")
    parser.add_argument("--sim-logs", type=int, default=8)
    parser.add_argument("--sim-duration-s", type=float, default=180.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        if args.source == "ngsim":
            (area,) = import_commonroad(sorted(args.data.glob("USA_Lanker-2_*.xml.gz")), tmp / "data")
            logs, map_path = area.log_paths, area.map_path
        else:
            from core.sim import generate_demo_area

            made = generate_demo_area(tmp / "data", n_logs=args.sim_logs, duration_s=args.sim_duration_s,
                                      encoding="protobuf")
            logs, map_path = made["logs"], made["map"]
        print(f"machine: {describe()}; backend {args.backend}; "
              f"{args.source}: {len(logs)} logs")
        results = {n: run_once(n, args.backend, logs, map_path, tmp) for n in (1, 2)}
    stages = ["annotate", "extract", "train", "tune", "evaluate", "package", "job_total"]
    print(f"{'stage':<10}" + "".join(f"{n} worker(s)".rjust(14) for n in results) + "   speed-up")
    for st in stages:
        one, two = results[1][st], results[2][st]
        print(f"{st:<10}{one:14.2f}{two:14.2f}   {one / two:6.2f}x")


if __name__ == "__main__":
    main()
