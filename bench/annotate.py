"""Throughput of label annotation + vector features (core.labels) on every NGSIM area.

    .venv/bin/python bench/annotate.py [--data ../shared/data/ngsim] [--repeat 3] [--profile]

Imports every NGSIM scenario (CommonRoad → MCAP logs, one area per map id) into a temporary directory,
decodes the logs and builds each area's MapIndex (not timed: they are inputs), then times
`annotate_with_features` over all logs, one process, one core. The first pass over an area also builds
its lane-geometry cache; it is timed separately ("cold") from the later passes ("warm"). Prints the
machine, the figures (obstacle-timestamps per second) and the label distributions per area.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import tempfile
import time
from pathlib import Path

from machine import describe

from core.importers.commonroad_scenarios import import_commonroad
from core.labels import LabelConfig, annotate_with_features, label_statistics
from core.logs.reader import read_log
from core.maps.index import MapIndex
from core.maps.json_format import parse_lane_graph_json


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared/data/ngsim")
    parser.add_argument("--repeat", type=int, default=3, help="warm passes over all logs")
    parser.add_argument("--profile", action="store_true", help="print the top functions of one warm pass")
    args = parser.parse_args()
    files = sorted(args.data.glob("*.xml.gz"))
    if not files:
        raise SystemExit(f"no NGSIM scenarios under {args.data}")
    config = LabelConfig()
    with tempfile.TemporaryDirectory() as tmp:
        areas = import_commonroad(files, Path(tmp))
        work = []
        for area in areas:
            graph = parse_lane_graph_json(area.map_path.read_bytes())
            index = MapIndex(graph)
            work.append((area.map_id, graph, index, [(p.stem, read_log(p)) for p in area.log_paths]))
    n_samples = sum(len(f.obstacles) for _, _, _, logs in work for _, log in logs for f in log.frames)

    def one_pass() -> tuple[float, dict[str, list]]:
        tables: dict[str, list] = {}
        t0 = time.perf_counter()
        for map_id, graph, index, logs in work:
            for name, log in logs:
                tables.setdefault(map_id, []).append(annotate_with_features(name, log, graph, index, config).labels)
        return time.perf_counter() - t0, tables

    cold, tables = one_pass()
    warm = [one_pass()[0] for _ in range(args.repeat)]
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        one_pass()
        prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(25)

    n_logs = sum(len(logs) for _, _, _, logs in work)
    print(f"machine: {describe()}")
    print(f"{len(files)} scenarios → {len(work)} areas, {n_logs} logs, {n_samples:,} obstacle samples")
    print(f"cold (geometry caches built)  {cold:6.2f} s  {n_samples / cold:10,.0f} obstacle-timestamps/s")
    best = min(warm) if warm else cold
    print(f"warm (best of {len(warm)})           {best:6.2f} s  {n_samples / best:10,.0f} obstacle-timestamps/s")
    print("label distributions per area:")
    for map_id in sorted(tables):
        print(map_id, json.dumps(label_statistics(tables[map_id])))


if __name__ == "__main__":
    main()
