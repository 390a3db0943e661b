"""Per-frame latency of the onboard Predictor with the default bundle config (docs/benchmarks.md,
"Onboard latency").

    .venv/bin/python bench/onboard.py [--reps 30] [--threads 2] [--raster-px 224] [--width-mult 1.0]

The bundle holds every model a default job trains, at its default size, with random weights (latency
does not depend on how well a model learned): semantic map + LSTM + uncertainty (MobileNetV2, 224 px),
the scene model, LSTM, pedestrian, exit and lane-sequence models, Kalman filter, constant velocity, and
generation with Apollo's cost weights, all on the demo map with its static layer. The dispatch is the
default one (the scene model first for vehicles; a bundle without a report keeps the listed order).

The frame of the issue: 50 obstacles, 6 caution vehicles, 34 normal vehicles and 10 pedestrians. The
ego drives east on W_in_0 with a plan through the junction; 8 vehicles ahead of it on its lane (the 6
nearest are caution, the cap), 32 on the other approaches, 10 pedestrians at the corners. Each
repetition warms the buffers for 3 s and then times 10 frames (`predict(frame, ego, plan)`, buffers,
features, scene, priority, rasters and models included), so the scene stays the same across reps.
FLEETCAST_BENCH_FRAMES=1 also prints the slowest frames and the mean per repetition.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

EGO_SPEED = 8.0


def _scene(geom, rng):  # noqa: ANN001, ANN202
    import numpy as np

    start, vel = np.zeros((50, 2)), np.zeros((50, 2))
    for i in range(8):  # ahead of the ego on its lane, 12 to 54 m, a little faster than it
        start[i], vel[i] = (-98.0 + 6.0 * i, -1.8), (EGO_SPEED + rng.uniform(0.0, 1.0), 0.0)
    lanes = [c for c, lane_id in enumerate(geom.lane_ids) if "_in_" in lane_id and lane_id[0] in "NSE"]
    for i in range(8, 40):
        pts = geom.points[lanes[i % len(lanes)]]
        k = int(rng.integers(0, len(pts) // 2))
        d = pts[k + 1] - pts[k]
        speed = rng.uniform(5.0, 12.0)
        start[i], vel[i] = pts[k], d / np.linalg.norm(d) * speed
    corners = np.array([(14.0, 14.0), (-14.0, 14.0), (-14.0, -14.0), (14.0, -14.0)])
    start[40:] = corners[np.arange(10) % 4] + rng.uniform(-3, 3, (10, 2))
    vel[40:] = rng.uniform(-1.5, 1.5, (10, 2))
    return start, vel


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--raster-px", type=int, default=224)
    ap.add_argument("--width-mult", type=float, default=1.0)
    args = ap.parse_args()
    os.environ["OMP_NUM_THREADS"] = str(args.threads)
    import numpy as np
    import torch
    from machine import describe

    from core.logs.contract import EgoPose, Obstacle, ObstacleType, PerceptionFrame, PlannedPoint, PlannedTrajectory
    from core.onboard.history import ObstacleBuffers
    from core.onboard.predictor import Predictor
    from tests.core.onboard.bundles import DEFAULT, untrained_models, write_onboard_bundle

    torch.set_num_threads(args.threads)
    sizes = {**DEFAULT, "semantic_lstm_uncertainty": {"raster_px": args.raster_px, "width_mult": args.width_mult}}
    with tempfile.TemporaryDirectory() as tmp:
        path = write_onboard_bundle(Path(tmp) / "b.tar", untrained_models(sizes))
        predictor = Predictor.from_bundle(path, threads=args.threads)
    start, vel = _scene(predictor.geom, np.random.default_rng(0))
    kinds = [ObstacleType.VEHICLE] * 40 + [ObstacleType.PEDESTRIAN] * 10
    t0_ns = 1_700_000_000_000_000_000

    def frame(rep: int, k: int) -> tuple[PerceptionFrame, EgoPose, PlannedTrajectory]:
        t, t_ns = k * 0.1, t0_ns + rep * 10_000_000_000 + k * 100_000_000
        pos = start + vel * t
        obs = [Obstacle(f"o{i}", kinds[i], *pos[i], float(np.arctan2(vel[i, 1], vel[i, 0])), *vel[i],
                        4.5 if i < 40 else 0.5, 1.8 if i < 40 else 0.5) for i in range(50)]
        ex = -110.0 + EGO_SPEED * t
        plan = PlannedTrajectory(t_ns, [PlannedPoint(s, ex + EGO_SPEED * s, -1.8, 0.0, EGO_SPEED)
                                        for s in np.arange(0.0, 8.01, 0.1)])
        return PerceptionFrame(t_ns, obs), EgoPose(t_ns, ex, -1.8, 0.0, EGO_SPEED, 0.0), plan

    spent: dict[str, float] = defaultdict(float)
    timing = {"on": False}  # only the timed frames' model time is added up
    for name, runner in predictor.runners.items():
        def timed(rows, priors, _predict=runner.predict, _name=name):  # noqa: ANN001, ANN202
            t = time.perf_counter()
            out = _predict(rows, priors)
            if timing["on"]:
                spent[_name] += time.perf_counter() - t
            return out
        runner.predict = timed
    times, roles = [], Counter()
    for rep in range(args.reps):
        predictor.buffers = ObstacleBuffers(predictor.buffers.config, predictor.buffers.history)
        timing["on"] = False
        for k in range(30):
            predictor.predict(*frame(rep, k))
        timing["on"] = True
        for k in range(30, 40):
            f = frame(rep, k)
            t = time.perf_counter()
            out = predictor.predict(*f)
            times.append(time.perf_counter() - t)
            roles.update(p.role for p in out)
    ms = np.array(times) * 1e3
    n = len(times)
    models = {p.role: p.model for p in out}
    print(f"machine: {describe()}; threads {args.threads}")
    print(f"bundle: semantic_lstm_uncertainty raster {args.raster_px} px, MobileNetV2 width {args.width_mult}; "
          f"dispatch {models}")
    print("per frame: " + ", ".join(f"{r} {c / n:g}" for r, c in sorted(roles.items())))
    print(f"{n} frames of 50 obstacles, to 8 s: p50 {np.percentile(ms, 50):.1f} ms, "
          f"p99 {np.percentile(ms, 99):.1f} ms, max {ms.max():.1f} ms (targets: p50 <= 20 ms, p99 <= 50 ms)")
    if os.environ.get("FLEETCAST_BENCH_FRAMES"):
        order = np.argsort(ms)[::-1][:8]
        print("slowest:", [(int(i // 10), int(i % 10), round(float(ms[i]), 1)) for i in order])
        print("per frame index:", np.round(ms.reshape(args.reps, 10).mean(axis=0), 1).tolist(),
              "per rep:", np.round(ms.reshape(args.reps, 10).mean(axis=1), 1).tolist())
    print("model time per frame (the raster model on its own thread, beside the others): "
          + ", ".join(f"{k} {v / n * 1e3:.1f} ms" for k, v in sorted(spent.items())))

if __name__ == "__main__":
    main()
