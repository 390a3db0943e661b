"""Feature rows of a real area built in-process (no service): import the NGSIM scenarios, annotate them
with the pipeline's own functions and split them as bench/ngsim_models.py does (whole overlap groups
held out). For benchmarks of the generator and the tuner, which need rows, not a trained bundle."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ngsim_models import AREAS, held_out

from core.features.annotate import annotate_tracks
from core.features.history import extract_history
from core.labels import annotate_with_features
from core.labels.lane_geometry import LaneGeometry, lane_geometry
from core.logs.reader import read_log
from core.logs.tracks import tracks_from_log
from core.maps.index import MapIndex
from core.maps.io import load_map
from core.models.base import TrainingData
from core.pipeline.config import JobConfig
from core.pipeline.steps import windows_for

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "ngsim"


@dataclass
class AreaRows:
    train: TrainingData
    held_out: TrainingData
    geom: LaneGeometry
    held_out_logs: list[str]


def area_rows(area: str, tmp: Path, cfg: JobConfig, data: Path = DATA) -> AreaRows:
    from core.importers.commonroad_scenarios import import_commonroad

    if not data.exists():
        raise SystemExit(f"no NGSIM data at {data} (see ../shared/data/README.md)")
    (imported,) = import_commonroad(sorted(data.glob(AREAS[area])), tmp / area)
    graph = load_map(imported.map_path.read_bytes())
    index = MapIndex(graph)
    held = set(held_out(imported.overlap_groups))
    parts: dict[bool, tuple[list, list, list, dict]] = {}
    for path in imported.log_paths:
        log = read_log(path)
        rt = log.metadata.road_test_id
        tracks = tracks_from_log(log)
        ann = annotate_with_features(rt, log, graph, index, cfg.labels)
        hist, labels, scenes, extra = parts.setdefault(path.stem in held, ([], [], [], {"lane_sequence": [],
                                                                                            "junction": []}))
        hist.append(extract_history(rt, tracks, cfg.history))
        labels.append(annotate_tracks(rt, tracks, cfg.annotate))
        scenes.append(ann.labels)
        extra["lane_sequence"].append(ann.lane_features)
        extra["junction"].append(ann.exit_features)
    rows = {k: windows_for(h, lab, cfg, extra=e, scenes=s)[0] for k, (h, lab, s, e) in parts.items()}
    return AreaRows(rows[False], rows[True], lane_geometry(index), sorted(held))
