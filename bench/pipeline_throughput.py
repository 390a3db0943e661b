"""Throughput of the offboard core steps on the real NGSIM logs: decode, annotate, extract, evaluate.

    .venv/bin/python bench/pipeline_throughput.py [--data ../shared/data/ngsim]

Imports every NGSIM scenario (CommonRoad → MCAP logs), then times each step over all logs and prints
samples per second. Figures go to docs/benchmarks.md with the machine they ran on.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from machine import describe

from core.features.annotate import annotate_tracks
from core.features.history import extract_history
from core.importers.commonroad_scenarios import import_commonroad
from core.logs.reader import read_log
from core.logs.tracks import tracks_from_log
from core.pipeline.config import job_config
from core.pipeline.steps import build_models, evaluate_models, windows_for


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared/data/ngsim")
    args = parser.parse_args()
    files = sorted(args.data.glob("*.xml.gz"))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        areas = import_commonroad(files, Path(tmp))
        t_import = time.perf_counter() - t0
        logs = [p for a in areas for p in a.log_paths]
        timings = {"decode": 0.0, "tracks": 0.0, "annotate": 0.0, "extract": 0.0}
        samples = 0
        hist, labels = [], []
        for path in logs:
            t = time.perf_counter()
            log = read_log(path)
            timings["decode"] += time.perf_counter() - t
            t = time.perf_counter()
            tracks = tracks_from_log(log)
            timings["tracks"] += time.perf_counter() - t
            t = time.perf_counter()
            lab = annotate_tracks(path.stem, tracks)
            timings["annotate"] += time.perf_counter() - t
            t = time.perf_counter()
            h = extract_history(path.stem, tracks)
            timings["extract"] += time.perf_counter() - t
            samples += len(lab)
            hist.append(h)
            labels.append(lab)
        cfg = job_config(None, None)
        t = time.perf_counter()
        data, _ = windows_for(hist, labels, cfg)
        models = build_models(cfg)
        evaluate_models(cfg, models, data)
        t_eval = time.perf_counter() - t
    print(f"machine: {describe()}")
    print(f"{len(files)} scenarios → {len(areas)} areas, {len(logs)} logs, {samples} obstacle samples; "
          f"import {t_import:.2f} s")
    for step, secs in timings.items():
        print(f"{step:<9} {secs:7.2f} s  {samples / secs:12,.0f} samples/s")
    print(f"evaluate  {t_eval:7.2f} s  {len(data.future_xy):,} windows, {len(models)} models")


if __name__ == "__main__":
    main()
