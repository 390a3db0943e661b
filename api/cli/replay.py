"""`fleetcast replay BUNDLE LOG.mcap --out PRED.mcap`: run a drive log through the onboard runtime as a
vehicle would, write its predictions as an MCAP channel (with Foxglove scene channels beside it), and
print the metrics on the report's evaluation windows (core/onboard/replay.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from api.cli.foxglove_scene import SceneRecording, record_log
from core.logs.contract import DriveLog
from core.logs.reader import read_log
from core.maps.model import LaneGraph
from core.onboard.predictor import ObstaclePrediction, Predictor
from core.onboard.replay import Replay, replay

console = Console()
PREDICTION_TOPIC = "/prediction/obstacles"
_SCHEMA = {"type": "object", "properties": {
    "timestamp_ns": {"type": "integer"},
    "predictions": {"type": "array", "items": {"type": "object", "properties": {
        "track_id": {"type": "string"}, "model": {"type": "string"}, "probability": {"type": "number"},
        "points": {"type": "array", "description": "[x, y] in the map frame every 0.1 s to 8 s"},
        "modes": {"type": "array", "description": "a multi-modal model's K trajectories, most probable first, "
                                                  "each as points; absent for a single-trajectory model"},
        "mode_probabilities": {"type": "array", "items": {"type": "number"}}}}}}}


def write_predictions(result: Replay, out: Path, log: DriveLog, graph: LaneGraph | None = None) -> None:
    """The predictions as JSON, one message per frame at the frame's time, beside Foxglove scene channels
    of the map, the obstacles, their ground truth and the predicted modes (api/cli/foxglove_scene.py)."""
    with SceneRecording(out) as rec:
        rec.json_channel(PREDICTION_TOPIC, "fleetcast.Predictions", _SCHEMA)
        record_log(rec, log, graph)
        for stamp, preds in result.frames:
            doc = {"timestamp_ns": stamp, "predictions": [_prediction(p) for p in preds]}
            rec.log_json(PREDICTION_TOPIC, stamp, doc)
            rec.predictions(stamp, preds)


def _prediction(p: ObstaclePrediction) -> dict:
    doc = {"track_id": p.track_id, "model": p.model, "probability": p.probability,
           "points": np.round(p.points, 3).tolist()}
    if p.modes is not None:
        doc["modes"] = np.round(p.modes, 3).tolist()
        doc["mode_probabilities"] = np.round(p.mode_probabilities, 4).tolist()
    return doc


def replay_command(bundle: Path = typer.Argument(..., help="A bundle archive (as pulled)"),
                   log: Path = typer.Argument(..., help="A drive log (MCAP)"),
                   out: Path = typer.Option(..., "--out", help="Where to write the predictions (MCAP)"),
                   as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON")) -> None:
    """Replay a log through the bundle on the onboard runtime; write predictions; print metrics."""
    predictor = Predictor.from_bundle(bundle)
    drive_log = read_log(log)
    result = replay(predictor, drive_log)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_predictions(result, out, drive_log, None if predictor.geom is None else predictor.geom.index.graph)
    if as_json:
        print(json.dumps({"windows": result.windows, "metrics": result.metrics}, indent=1))
        return
    table = Table(title=f"Replay of {log.name}: {result.windows} evaluation windows, predictions in {out}")
    for col in ("model", "horizon", "N", "ADE (m)", "FDE (m)", "minADE6 (m)", "minFDE6 (m)", "MR6"):
        table.add_column(col)

    def fmt(row: dict, key: str, spec: str = ".3f") -> str:
        return "-" if row.get(key) is None else format(row[key], spec)

    for name, m in result.metrics.items():
        for row in m["overall"]:
            table.add_row(name, f"{row['horizon_s']:g} s", str(row["count"]), fmt(row, "ade_m"), fmt(row, "fde_m"),
                          fmt(row, "min_ade6_m"), fmt(row, "min_fde6_m"), fmt(row, "miss_rate_6", ".1%"))
    console.print(table)
