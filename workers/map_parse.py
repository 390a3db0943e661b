"""Parsing an uploaded map in a child process, under a memory and a time cap.

A map is untrusted input that a parser turns into a tree many times its size. In a child process the
cost of a hostile one is bounded and given back when the child exits: its address space is capped
(RLIMIT_AS, set by the child itself before it imports the parsers), it is killed past the time limit,
and the worker that spawned it neither grows nor stalls. The element-count limits of core/maps/limits.py
reject the usual bombs with a clear reason long before either cap is reached.

Run as `python -m workers.map_parse SOURCE OUT FORMAT MEMORY_MIB OPTIONS_JSON`: it writes the normalised lane
graph to OUT and prints one JSON line, {"format", "summary"} or {"rejected": reason}. The summary carries
the import report (what a tolerant import repaired or skipped).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class ParsedMap:
    source_format: str
    summary: dict[str, Any]
    lane_graph_json: bytes


@dataclass(frozen=True)
class MapRejection:
    reason: str


def parse_map_file(source: Path, out: Path, fmt: str | None, memory_mib: int, timeout_s: float,
                   options: dict[str, Any] | None = None) -> ParsedMap | MapRejection:
    """Parse `source` in a child process (with MapImportOptions as a dict); the normalised lane graph
    goes through `out`."""
    # One thread for the numeric libraries: the child must not claim the worker's cores, and every BLAS
    # thread reserves address space of its own.
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "workers.map_parse", str(source), str(out), fmt or "", str(memory_mib),
           json.dumps(options or {})]
    try:
        done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return MapRejection(f"map parsing took longer than the limit of {timeout_s:g} s")
    lines = done.stdout.strip().splitlines()
    if done.returncode != 0 or not lines:
        if done.returncode < 0:
            return MapRejection(f"map parser was stopped by signal {-done.returncode} "
                                f"(memory limit {memory_mib} MiB)")
        raise RuntimeError(f"map parser exited with {done.returncode}: {done.stderr[-2000:]}")
    result = json.loads(lines[-1])
    if "rejected" in result:
        return MapRejection(result["rejected"])
    return ParsedMap(result["format"], result["summary"], out.read_bytes())


def _child(source: str, out: str, fmt: str, memory_mib: int, options_json: str) -> dict[str, Any]:
    limit = memory_mib * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    from core.errors import FleetcastError
    from core.maps.io import ImportReport, MapImportOptions, detect_format, load_map, map_summary
    from core.maps.json_format import dump_lane_graph_json

    try:
        options = MapImportOptions.from_dict(json.loads(options_json))
        report = ImportReport()
        data = Path(source).read_bytes()
        detected = fmt or detect_format(data)
        graph = load_map(data, detected, options, report)
        del data
        Path(out).write_bytes(dump_lane_graph_json(graph))
        return {"format": detected, "summary": {**map_summary(graph), "import_report": report.as_dict()}}
    except FleetcastError as e:
        return {"rejected": str(e)}
    except MemoryError:
        return {"rejected": f"map needs more than the parser's memory limit of {memory_mib} MiB"}


if __name__ == "__main__":
    print(json.dumps(_child(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5])))
