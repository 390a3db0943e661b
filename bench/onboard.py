"""Per-frame latency of the onboard Predictor (docs/benchmarks.md, "Onboard latency").

    .venv/bin/python bench/onboard.py [--frames 300] [--threads 2]

The frame of the issue: 50 obstacles, 40 vehicles and 10 pedestrians, each with a full 2 s history
(the buffers are warmed for 3 s first). The bundle holds a default-size LSTM (hidden 128, trained one
epoch on synthetic arcs: latency does not depend on how well it learned), the Kalman filter and constant
velocity; the runtime's first version runs the history-only models, so vehicles go to the LSTM and
pedestrians to the Kalman filter. Timed: `predict(frame)`, buffers and features included.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--generation", action="store_true",
                    help="bundle the demo map and Apollo's cost weights: vehicles go to trajectory generation")
    args = ap.parse_args()
    os.environ["OMP_NUM_THREADS"] = str(args.threads)
    import dataclasses

    import numpy as np
    import torch
    from machine import describe

    from core.bundles.archive import model_entries, write_bundle
    from core.logs.contract import Obstacle, ObstacleType, PerceptionFrame
    from core.maps.json_format import dump_lane_graph_json
    from core.models.kalman import KalmanModel
    from core.models.neural.trajectory import LSTMModel
    from core.onboard.predictor import Predictor
    from core.sim import demo_map
    from core.trajectory.config import GenerationConfig
    from core.trajectory.cost import APOLLO_DEFAULT
    from tests.core.models.neural_data import arc_rows

    torch.set_num_threads(args.threads)
    lstm = LSTMModel.from_overrides({"epochs": 1})
    lstm.fit(arc_rows(256, seed=0))
    with tempfile.TemporaryDirectory() as tmp:
        files, entries = model_entries({"lstm": lstm, "kalman": KalmanModel()}, Path(tmp))
        manifest = {"area": "bench", "version": 1, "models": entries}
        if args.generation:
            files["map.json"] = dump_lane_graph_json(demo_map())
            manifest["map"] = {"path": "map.json", "format": "fleetcast-json"}
            manifest["trajectory_cost"] = {"source": "default", "weights": APOLLO_DEFAULT.as_dict(),
                                           "generation": dataclasses.asdict(GenerationConfig())}
        path = Path(tmp) / "b.tar"
        write_bundle(path, manifest, files, {"metrics": {}})
        predictor = Predictor.from_bundle(path)
    rng = np.random.default_rng(0)
    start = rng.uniform(-100, 100, (50, 2))
    vel = np.concatenate([rng.uniform(-12, 12, (40, 2)), rng.uniform(-1.5, 1.5, (10, 2))])
    if args.generation:
        # Vehicles on the demo map's inbound lanes, driving along them, so that each has lane sequences.
        geom = predictor.geom
        lanes = [c for c, lane_id in enumerate(geom.lane_ids) if "_in_" in lane_id]
        for i in range(40):
            pts = geom.points[lanes[i % len(lanes)]]
            k = int(rng.integers(0, max(1, len(pts) // 3)))
            d = pts[k + 1] - pts[k]
            speed = rng.uniform(5.0, 12.0)
            start[i], vel[i] = pts[k] - d / np.linalg.norm(d) * speed * 3.0, d / np.linalg.norm(d) * speed
    kinds = [ObstacleType.VEHICLE] * 40 + [ObstacleType.PEDESTRIAN] * 10

    def frame(k: int) -> PerceptionFrame:
        t = k * 0.1
        obs = [Obstacle(f"o{i}", kinds[i], *(start[i] + vel[i] * t), float(np.arctan2(vel[i, 1], vel[i, 0])),
                        *vel[i], 4.5 if i < 40 else 0.5, 1.8 if i < 40 else 0.5) for i in range(50)]
        return PerceptionFrame(1_700_000_000_000_000_000 + k * 100_000_000, obs)

    for k in range(30):
        predictor.predict(frame(k))
    times = []
    for k in range(30, 30 + args.frames):
        f = frame(k)
        t0 = time.perf_counter()
        out = predictor.predict(f)
        times.append(time.perf_counter() - t0)
        assert len(out) == 50
    ms = np.array(times) * 1e3
    print(f"machine: {describe()}; threads {args.threads}")
    used = sorted({p.model for p in out})
    print(f"{args.frames} frames of 50 obstacles (40 vehicles, 10 pedestrians; models {used}), to 8 s: "
          f"p50 {np.percentile(ms, 50):.1f} ms, p99 {np.percentile(ms, 99):.1f} ms, max {ms.max():.1f} ms")


if __name__ == "__main__":
    main()
