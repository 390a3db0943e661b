"""Import CommonRoad 2020a scenarios (e.g. the NGSIM conversions) as Fleetcast areas and drive logs.

One area per map id (the benchmark id without its last two parts: `USA_Lanker-2_10_T-1` ->
`USA_Lanker-2`). Scenarios of one map id share lanelets but each file is translated by its own offset,
so every scenario is aligned onto the first one (by sorted benchmark id) and its obstacles shifted into
that frame. Layout written under `out_dir`:

    <map_id>/map.json               the reference scenario's lane graph (core.maps.json_format)
    <map_id>/logs/<benchmark>.mcap  one log per scenario; no ego, the planning-problem ego is no obstacle
    <map_id>/alignment.json         reference scenario and each scenario's solved offset and residual
    <map_id>/overlap_groups.json    scenarios that share vehicles, to keep on one side of a data split

With `tiled_area`, every map id becomes one section of a single area of that name instead: its map lays
the sections side by side along x, each TILE_GAP_M past the last one's end, with lane ids prefixed by
the map id, and each section's logs are shifted with it. That is for recordings of disjoint road
sections, each in its own frame (NGSIM US-101: 27 sections): one area, one map frame, and every vehicle
on its own section's lanes, farther from any other section than a model looks (core.models.scene).

Every input is read, aligned and converted before anything is written, and each area directory is
published whole (core.importers.staging), so bad input leaves `out_dir` as it was.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from core.errors import ConfigError, ImportDataError, MapImportError
from core.grouping import connected_groups
from core.importers.alignment import Translation, solve_translation
from core.importers.commonroad_xml import CrScenario, read_scenario
from core.importers.overlap import (
    DEFAULT_OVERLAP,
    AlignedTrack,
    OverlapConfig,
    shared_vehicles,
)
from core.importers.staging import staged_directory
from core.logs.contract import DriveLog, LogMetadata, Obstacle, PerceptionFrame, Topics
from core.logs.validate import DEFAULT_TOPICS, validate_log
from core.logs.writer import write_log
from core.maps.commonroad import parse_commonroad_map
from core.maps.json_format import dump_lane_graph_json, parse_lane_graph_json
from core.maps.model import Crosswalk, Junction, Lane, LaneGraph

# Timestamps are step * time step from zero: CommonRoad scenarios carry no wall-clock time, and a made-up
# epoch would look like information. Logs of one area therefore share a time axis only per scenario.
EPOCH_NS = 0
TILE_GAP_M = 1000.0  # between tiled sections: beyond every radius a model reads (core/models/scene/config.py)


@dataclass(frozen=True, slots=True)
class ImportedScenario:
    benchmark_id: str
    source: Path
    log_path: Path
    offset_m: tuple[float, float]  # added to the scenario's coordinates to reach the area frame
    residual_std_m: float
    n_tracks: int
    n_frames: int


@dataclass(frozen=True, slots=True)
class ImportedArea:
    map_id: str
    directory: Path
    map_path: Path
    reference: str  # benchmark id whose coordinate frame is the area frame
    scenarios: list[ImportedScenario]
    # Connected components of scenarios that share a vehicle sample for sample (same positions at one
    # time shift while moving): a train/evaluation split must keep each group on one side.
    overlap_groups: list[list[str]]
    # Wider and more conservative: scenarios sharing an obstacle id with identical dimensions. In the
    # NGSIM conversion ids are NGSIM vehicle ids, so this also links consecutive, non-overlapping windows
    # that the same vehicle drives through.
    track_id_groups: list[list[str]]
    overlap_groups_path: Path

    @property
    def log_paths(self) -> list[Path]:
        return [s.log_path for s in self.scenarios]


@dataclass(slots=True)
class _AreaPlan:
    map_id: str
    map_json: bytes
    scenarios: list[CrScenario]
    translations: list[Translation]
    logs: list[DriveLog]
    overlap_doc: dict
    overlap_groups: list[list[str]]
    track_id_groups: list[list[str]]


def import_commonroad(
    files: Iterable[Path | str],
    out_dir: Path | str,
    encoding: str = "json",
    *,
    topics: Topics = DEFAULT_TOPICS,
    vehicle_id: str = "ngsim",
    overlap: OverlapConfig = DEFAULT_OVERLAP,
    tiled_area: str | None = None,
) -> list[ImportedArea]:
    """Import scenario files (gzipped or plain XML) into one area per map id, sorted by map id; or, with
    `tiled_area`, into one area of that name whose map holds every map id as a section (module doc)."""
    if encoding not in ("json", "protobuf"):
        raise ConfigError("log encoding must be 'json' or 'protobuf'", encoding=encoding)
    by_area = _group_by_map_id([read_scenario(Path(f)) for f in files])
    if tiled_area is not None:
        if not tiled_area or "/" in tiled_area or tiled_area.startswith("."):
            raise ConfigError("tiled area name must be a plain directory name", tiled_area=tiled_area)
        plan = _tile([_plan_area(m, by_area[m], vehicle_id, overlap, topics) for m in sorted(by_area)], tiled_area)
        return [_write_area(plan, Path(out_dir), encoding, topics)]
    plans = [_plan_area(m, by_area[m], vehicle_id, overlap, topics) for m in sorted(by_area)]
    return [_write_area(plan, Path(out_dir), encoding, topics) for plan in plans]


def scenario_to_log(scenario: CrScenario, offset_m: tuple[float, float], area: str, vehicle_id: str) -> DriveLog:
    """One frame per time step from the first to the last state of any obstacle, obstacles by track id."""
    if not scenario.obstacles:
        raise ImportDataError("scenario has no dynamic obstacles", file=str(scenario.source))
    step_ns = round(scenario.time_step_s * 1e9)
    by_step: dict[int, list[Obstacle]] = {}
    for o in sorted(scenario.obstacles, key=lambda o: o.id):
        xs = (o.xy[:, 0] + offset_m[0]).tolist()
        ys = (o.xy[:, 1] + offset_m[1]).tolist()
        heading = np.arctan2(np.sin(o.orientation), np.cos(o.orientation))
        # CommonRoad velocity is the scalar speed along the orientation.
        vxs = (o.speed_mps * np.cos(o.orientation)).tolist()
        vys = (o.speed_mps * np.sin(o.orientation)).tolist()
        for k, step in enumerate(o.steps.tolist()):
            by_step.setdefault(step, []).append(
                Obstacle(o.id, o.type, xs[k], ys[k], float(heading[k]), vxs[k], vys[k], o.length_m, o.width_m)
            )
    first, last = min(by_step), max(by_step)
    frames = [PerceptionFrame(EPOCH_NS + k * step_ns, by_step.get(k, [])) for k in range(first, last + 1)]
    meta = LogMetadata(road_test_id=scenario.benchmark_id, vehicle_id=vehicle_id, area=area)
    return DriveLog(frames=frames, metadata=meta)


def _group_by_map_id(scenarios: list[CrScenario]) -> dict[str, list[CrScenario]]:
    by_id: dict[str, CrScenario] = {}
    for s in scenarios:
        seen = by_id.get(s.benchmark_id)
        if seen is not None and seen.source.resolve() != s.source.resolve():
            raise ImportDataError(
                "two files carry the same benchmark id",
                file=str(s.source),
                other_file=str(seen.source),
                benchmark_id=s.benchmark_id,
            )
        by_id[s.benchmark_id] = s
    out: dict[str, list[CrScenario]] = {}
    for bid in sorted(by_id):
        out.setdefault(by_id[bid].map_id, []).append(by_id[bid])
    return out


def _plan_area(
    map_id: str, scenarios: list[CrScenario], vehicle_id: str, cfg: OverlapConfig, topics: Topics
) -> _AreaPlan:
    ref = scenarios[0]
    try:
        graph = parse_commonroad_map(ref.raw)
        map_json = dump_lane_graph_json(graph)
    except MapImportError as exc:
        raise ImportDataError(f"lane graph: {exc.message}", file=str(ref.source), **exc.where) from exc
    translations = [solve_translation(ref.lanelet_points, s.lanelet_points, source=s.source) for s in scenarios]
    logs = [scenario_to_log(s, t.offset_m, map_id, vehicle_id) for s, t in zip(scenarios, translations, strict=True)]
    for s, log in zip(scenarios, logs, strict=True):
        # The writer validates too, but only once writing has begun; bad input must fail before that.
        validate_log(log, topics, file=str(s.source))
    overlap_doc, groups = _overlap(scenarios, translations, cfg)
    id_groups = _track_id_groups(scenarios)
    overlap_doc["track_id_groups"] = id_groups
    return _AreaPlan(map_id, map_json, scenarios, translations, logs, overlap_doc, groups, id_groups)


def _tile(plans: list[_AreaPlan], name: str) -> _AreaPlan:
    """One plan of the sections `plans`, side by side along x (module doc)."""
    lanes: dict[str, Lane] = {}
    junctions: dict[str, Junction] = {}
    crosswalks: dict[str, Crosswalk] = {}
    scenarios, translations, logs, groups, id_groups, pairs = [], [], [], [], [], []
    x_end = None
    for plan in plans:
        graph = parse_lane_graph_json(plan.map_json)
        points = np.concatenate([lane.centerline for lane in graph.lanes.values()])
        lo, hi = points.min(axis=0), points.max(axis=0)
        shift = np.array([0.0 if x_end is None else x_end + TILE_GAP_M - lo[0], -lo[1]])
        x_end = hi[0] + shift[0]
        prefix = f"{plan.map_id}/"
        lanes.update({prefix + k: _shifted_lane(v, prefix, shift) for k, v in graph.lanes.items()})
        junctions.update({prefix + k: Junction(prefix + k, v.polygon + shift) for k, v in graph.junctions.items()})
        crosswalks.update({prefix + k: Crosswalk(prefix + k, v.polygon + shift) for k, v in graph.crosswalks.items()})
        for scenario, t in zip(plan.scenarios, plan.translations, strict=True):
            moved = replace(t, offset_m=(t.offset_m[0] + float(shift[0]), t.offset_m[1] + float(shift[1])))
            scenarios.append(scenario)
            translations.append(moved)
            logs.append(scenario_to_log(scenario, moved.offset_m, name, plan.logs[0].metadata.vehicle_id))
        groups += plan.overlap_groups
        id_groups += plan.track_id_groups
        pairs += plan.overlap_doc["shared_pairs"]
    doc = {**plans[0].overlap_doc, "groups": groups, "shared_pairs": pairs, "track_id_groups": id_groups}
    map_json = dump_lane_graph_json(LaneGraph(lanes, junctions, crosswalks))
    return _AreaPlan(name, map_json, scenarios, translations, logs, doc, groups, id_groups)


def _shifted_lane(lane: Lane, prefix: str, shift: np.ndarray) -> Lane:
    def named(lane_id: str | None) -> str | None:
        return None if lane_id is None else prefix + lane_id

    return replace(
        lane, id=prefix + lane.id, centerline=lane.centerline + shift,
        predecessors=[prefix + p for p in lane.predecessors], successors=[prefix + p for p in lane.successors],
        left_neighbor=named(lane.left_neighbor), right_neighbor=named(lane.right_neighbor),
        junction_id=named(lane.junction_id),
        left_boundary=None if lane.left_boundary is None else lane.left_boundary + shift,
        right_boundary=None if lane.right_boundary is None else lane.right_boundary + shift)


def _overlap(
    scenarios: list[CrScenario], translations: list[Translation], cfg: OverlapConfig
) -> tuple[dict, list[list[str]]]:
    tracks = {
        s.benchmark_id: [AlignedTrack(o.id, o.steps, o.xy + np.asarray(t.offset_m)) for o in s.obstacles]
        for s, t in zip(scenarios, translations, strict=True)
    }
    pairs, edges = [], []
    for a, b in itertools.combinations(scenarios, 2):
        if a.time_step_s != b.time_step_s:
            continue  # different sampling: no sample can be shared
        shared = shared_vehicles(tracks[a.benchmark_id], tracks[b.benchmark_id], a.time_step_s, cfg)
        if not shared:
            continue
        edges.append((a.benchmark_id, b.benchmark_id))
        shifts = sorted({v.step_shift for v in shared})
        pairs.append(
            {
                "a": a.benchmark_id,
                "b": b.benchmark_id,
                "n_shared_vehicles": len(shared),
                # How much later b's time zero is than a's, per shared vehicle (one value if consistent).
                "b_starts_after_a_s": [round(-k * a.time_step_s, 6) for k in shifts],
            }
        )
    groups = connected_groups([s.benchmark_id for s in scenarios], edges)
    doc = {
        "criterion": {
            "tolerance_m": cfg.tolerance_m,
            "min_common_steps": cfg.min_common_steps,
            "min_motion_m": cfg.min_motion_m,
            "min_speed_mps": cfg.min_speed_mps,
        },
        "groups": groups,
        "shared_pairs": pairs,
    }
    return doc, groups


def _track_id_groups(scenarios: list[CrScenario]) -> list[list[str]]:
    keys = {s.benchmark_id: {(o.id, o.length_m, o.width_m) for o in s.obstacles} for s in scenarios}
    edges = [(a, b) for a, b in itertools.combinations(sorted(keys), 2) if keys[a] & keys[b]]
    return connected_groups(sorted(keys), edges)


def _write_area(plan: _AreaPlan, out_dir: Path, encoding: str, topics: Topics) -> ImportedArea:
    final = out_dir / plan.map_id
    alignment = {
        "reference": plan.scenarios[0].benchmark_id,
        "scenarios": {
            s.benchmark_id: {
                "source": s.source.name,
                "offset_m": list(t.offset_m),
                "residual_std_m": t.residual_std_m,
                "residual_max_m": t.residual_max_m,
            }
            for s, t in zip(plan.scenarios, plan.translations, strict=True)
        },
    }
    with staged_directory(final) as stage:
        (stage / "logs").mkdir()
        (stage / "map.json").write_bytes(plan.map_json)
        (stage / "alignment.json").write_text(json.dumps(alignment, indent=1) + "\n", encoding="utf-8")
        (stage / "overlap_groups.json").write_text(json.dumps(plan.overlap_doc, indent=1) + "\n", encoding="utf-8")
        for s, log in zip(plan.scenarios, plan.logs, strict=True):
            write_log(stage / "logs" / f"{s.benchmark_id}.mcap", log, encoding=encoding, topics=topics)
    scenarios = [
        ImportedScenario(
            benchmark_id=s.benchmark_id,
            source=s.source,
            log_path=final / "logs" / f"{s.benchmark_id}.mcap",
            offset_m=t.offset_m,
            residual_std_m=t.residual_std_m,
            n_tracks=len(s.obstacles),
            n_frames=len(log.frames),
        )
        for s, t, log in zip(plan.scenarios, plan.translations, plan.logs, strict=True)
    ]
    return ImportedArea(
        map_id=plan.map_id,
        directory=final,
        map_path=final / "map.json",
        reference=plan.scenarios[0].benchmark_id,
        scenarios=scenarios,
        overlap_groups=plan.overlap_groups,
        track_id_groups=plan.track_id_groups,
        overlap_groups_path=final / "overlap_groups.json",
    )
