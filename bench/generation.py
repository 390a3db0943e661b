"""Throughput of trajectory generation on one core, path search included (docs/benchmarks.md,
"Trajectory generation"). Target: at least 200 obstacles/s per core with 100 candidates each.

    .venv/bin/python bench/generation.py [--area lanker2] [--frames 400]

Real poses from NGSIM Lankershim, frame by frame as the onboard runtime sees them: every vehicle of a
frame is map-matched and gets its candidate lane sequences in one call (core.trajectory.intentions
.search_lane_sequences), then each obstacle's reference paths, candidates, sub-costs and posterior
(core.trajectory.generate). The first pass starts with empty per-map memos (routes, candidate sets,
reference paths), the second runs with them warm, as a vehicle does after its first minutes in an area.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from area_rows import area_rows  # noqa: E402
from machine import describe  # noqa: E402

from core.labels.config import LabelConfig  # noqa: E402
from core.pipeline.config import job_config  # noqa: E402
from core.trajectory.cost import APOLLO_DEFAULT  # noqa: E402
from core.trajectory.generate import generate  # noqa: E402
from core.trajectory.intentions import lane_sequence_intentions, search_lane_sequences, straight_intention  # noqa: E402
from core.trajectory.state import states_from_history  # noqa: E402


def frames_of(data, limit: int) -> list[np.ndarray]:  # noqa: ANN001 - TrainingData
    vehicles = np.flatnonzero(data.features["history"]["type"] == 0)
    keys = np.stack([data.log_index[vehicles], data.keys["timestamp_ns"][vehicles]], 1)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    groups = [vehicles[inverse.reshape(-1) == k] for k in range(inverse.max() + 1)]
    groups.sort(key=len, reverse=True)  # the busiest frames: what the runtime must keep up with
    return groups[:limit]


def run(data, geom, frames: list[np.ndarray], cfg) -> dict:  # noqa: ANN001
    label_cfg = LabelConfig()
    counts, distinct, per_obstacle, speeds = [], [], [], []
    t0 = time.perf_counter()
    for rows in frames:
        hist = {k: v[rows] for k, v in data.features["history"].items()}
        states = states_from_history(hist, cfg.annotate.step_s, cfg.generation)
        f0 = time.perf_counter()
        routes = search_lane_sequences(geom, states, label_cfg)
        share = (time.perf_counter() - f0) / len(states)
        for state, r in zip(states, routes, strict=True):
            o0 = time.perf_counter()
            intents = lane_sequence_intentions(geom, state, r, None, cfg.generation) if r else \
                straight_intention(state, cfg.generation)
            g = generate(state, intents, APOLLO_DEFAULT, cfg.generation)
            per_obstacle.append(time.perf_counter() - o0 + share)
            counts.append(len(g.candidates))
            distinct.append(int(g.candidates.feasible.sum()))
            speeds.append(state.speed_mps)
    total = time.perf_counter() - t0
    counts, distinct, per_obstacle = np.array(counts), np.array(distinct), np.array(per_obstacle)
    big = counts >= 100
    return {"obstacles": len(counts), "seconds": round(total, 3), "obstacles_per_s": round(len(counts) / total, 1),
            "candidates_mean": round(float(counts.mean()), 1), "candidates_p50": int(np.median(counts)),
            "share_with_100_or_more": round(float(big.mean()), 3),
            # Feasible and distinct: what the posterior actually ranks (copies and limit-breakers out).
            "ranked_candidates_mean": round(float(distinct.mean()), 1),
            "ranked_candidates_mean_moving": round(float(distinct[np.array(speeds) > 1.0].mean()), 1),
            "obstacles_per_s_with_100_or_more": round(float(1.0 / per_obstacle[big].mean()), 1) if big.any() else None,
            "ms_per_obstacle_p50": round(float(np.median(per_obstacle) * 1e3), 3),
            "ms_per_obstacle_p99": round(float(np.percentile(per_obstacle, 99) * 1e3), 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--area", default="lanker2")
    ap.add_argument("--frames", type=int, default=400)
    args = ap.parse_args()
    cfg = job_config(["constant_velocity"], None)
    print(f"machine: {describe()}; OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        rows = area_rows(args.area, Path(tmp), cfg)
    frames = frames_of(rows.train, args.frames)
    rows.geom.memo.clear()
    cold = run(rows.train, rows.geom, frames, cfg)
    warm = run(rows.train, rows.geom, frames, cfg)
    print(f"grid: {cfg.generation.profiles_per_path} profiles per path "
          f"({len(cfg.generation.end_times_s)} end times x {len(cfg.generation.mean_accels_mps2)} accelerations x "
          f"{len(cfg.generation.lateral_times_s) + cfg.generation.lateral_hold} lateral)")
    for name, r in (("cold memos", cold), ("warm memos", warm)):
        print(f"{name}: {r}")


if __name__ == "__main__":
    sys.exit(main())
