"""Synthetic drive logs of a demo area, for demos, tests and trying the pipeline without real data.

`generate_demo_area` writes the demo map and a few simulated logs; `simulate` (core.sim.scenario)
returns one log in memory; `demo_map` (core.sim.demo_map) returns the lane graph.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from core.errors import ConfigError
from core.logs.writer import write_log
from core.maps.json_format import dump_lane_graph_json
from core.sim.demo_map import demo_map
from core.sim.scenario import simulate, simulate_with_truth

__all__ = ["demo_map", "generate_demo_area", "log_seed", "simulate", "simulate_with_truth"]

_ENCODINGS = ("json", "protobuf", "mixed")


def log_seed(seed: int, index: int) -> int:
    """The seed of log `index` of an area generated with `seed`: distinct per log, stable per pair."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def generate_demo_area(
    out_dir: Path | str,
    n_logs: int = 4,
    seed: int = 0,
    duration_s: float = 60.0,
    encoding: str = "json",
) -> dict:
    """Write `out_dir/map.json` and `out_dir/logs/demo_<i>.mcap`; "mixed" alternates json and protobuf.

    Returns {"map": Path, "logs": [Path], "seeds": [int], "encodings": [str]}.
    """
    if encoding not in _ENCODINGS:
        raise ConfigError(f"encoding must be one of {_ENCODINGS}", encoding=encoding)
    if n_logs < 0:
        raise ConfigError("n_logs must be non-negative", n_logs=n_logs)
    out = Path(out_dir)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    map_path = out / "map.json"
    _write_atomic(map_path, dump_lane_graph_json(demo_map()))
    logs, seeds, encodings = [], [], []
    for i in range(n_logs):
        s = log_seed(seed, i)
        enc = ("json", "protobuf")[i % 2] if encoding == "mixed" else encoding
        path = out / "logs" / f"demo_{i}.mcap"
        write_log(path, simulate(s, duration_s=duration_s), encoding=enc)
        logs.append(path)
        seeds.append(s)
        encodings.append(enc)
    return {"map": map_path, "logs": logs, "seeds": seeds, "encodings": encodings}


def _write_atomic(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
