"""Semantic-map raster throughput on a real NGSIM map, against re-drawing the map from vectors per sample.

    .venv/bin/python bench/raster.py [--data ../shared/data/ngsim] [--seconds 2] [--png DIR]

Scene: the busiest frame of the first USA_Lanker-2 scenario, 30 agents with 1 s of history, each agent
the target in turn (core.sim's demo map and a simulated log where the NGSIM data is absent). One thread
on one core. Prints rasters/s at 224 px and 400 px, both crop modes, the vector baseline and the ratio,
static-layer sizes of every NGSIM map, and the machine. `--png DIR` also writes a straight drive, a turn
in a junction and a lane change found in the tracks. Figures go to docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
from machine import describe

from core.importers.commonroad_scenarios import import_commonroad
from core.logs.reader import read_log
from core.logs.tracks import Track, tracks_from_log
from core.maps.index import MapIndex, wrap_angle
from core.maps.json_format import parse_lane_graph_json
from core.maps.model import LaneGraph
from core.raster import AgentsAtTime, RasterConfig, agents_from_tracks, render_raster, render_static_layer
from core.raster.drawing import map_primitives
from core.raster.static_layer import StaticLayer
from core.raster.vector_baseline import render_vector_baseline

N_AGENTS = 30
DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ngsim"


def pin_one_core() -> None:
    cv2.setNumThreads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def load_area(data: Path, tmp: Path) -> tuple[str, LaneGraph, list[dict[str, Track]]]:
    files = sorted(data.glob("USA_Lanker-2_*.xml.gz"))
    if not files:
        from core.sim import demo_map, simulate

        print(f"no NGSIM data at {data}: using the demo map and a simulated log")
        return "demo", demo_map(), [tracks_from_log(simulate(0, duration_s=30.0, n_vehicles=40))]
    area = import_commonroad(files, tmp)[0]
    graph = parse_lane_graph_json(area.map_path.read_bytes())
    return area.map_id, graph, [tracks_from_log(read_log(p)) for p in area.log_paths]


def busiest_scene(tracks: dict[str, Track], config: RasterConfig) -> AgentsAtTime:
    """The frame with the most agents whose whole history is present, cut to the N_AGENTS nearest to
    their centroid (a dense 40 m crop, as around an intersection)."""
    stamps, counts = np.unique(np.concatenate([t.timestamps_ns for t in tracks.values()]), return_counts=True)
    best = None
    for ts in stamps[np.argsort(-counts)][:20]:
        agents = agents_from_tracks(tracks, int(ts), config.history_s, config.step_s, config.max_gap_s)
        full = np.flatnonzero(agents.valid.all(axis=1))
        if best is None or len(full) > len(best[1]):
            best = (agents, full)
    agents, full = best
    centre = agents.xy[full, -1].mean(axis=0)
    keep = full[np.argsort(np.linalg.norm(agents.xy[full, -1] - centre, axis=1))[:N_AGENTS]]
    keep.sort()
    return AgentsAtTime(
        track_ids=tuple(agents.track_ids[i] for i in keep), xy=agents.xy[keep], heading=agents.heading[keep],
        valid=agents.valid[keep], length=agents.length[keep], width=agents.width[keep],
        types=agents.types[keep], step_s=agents.step_s,
    )


def rate(fn: Callable[[int], object], n_targets: int, seconds: float) -> float:
    """Rasters per CPU second of this process, each target in turn, for about `seconds` after a warm-up
    pass. CPU time rather than wall time: on a shared machine other load would otherwise show up as a
    slower rasterizer. The best of three runs, for the same reason."""
    for i in range(n_targets):
        fn(i)
    best = 0.0
    for _ in range(3):
        done, start = 0, time.process_time()
        while time.process_time() - start < seconds / 3:
            for i in range(n_targets):
                fn(i)
            done += n_targets
        best = max(best, done / (time.process_time() - start))
    return best


def bench(graph: LaneGraph, agents: AgentsAtTime, seconds: float) -> None:
    n = len(agents.track_ids)
    prims = map_primitives(graph)
    for out in (224, 400):
        results = {}
        for mode in ("direct", "crop_resize"):
            config = RasterConfig(output_px=out, resample=mode)
            layer = render_static_layer(prims, config)
            results[mode] = rate(lambda i, c=config, la=layer: render_raster(la, agents, i, c), n, seconds)
        config = RasterConfig(output_px=out)
        layer = render_static_layer(prims, config)
        baseline = rate(lambda i, c=config: render_vector_baseline(prims, agents, i, c), n, seconds)
        line = f"{out} px: static layer + warp {results['direct']:,.0f} rasters/s"
        if out != config.crop_px:
            line += f" (warp to 400 then area-resize: {results['crop_resize']:,.0f}/s)"
        print(line + f"; vector re-render {baseline:,.0f}/s; ratio {results['direct'] / baseline:.1f}x")
        if out != config.crop_px:
            direct = [render_raster(layer, agents, i, config).image.astype(int) for i in range(n)]
            cr = RasterConfig(output_px=out, resample="crop_resize")
            smooth = [render_raster(layer, agents, i, cr).image.astype(int) for i in range(n)]
            diff = np.abs(np.stack(direct) - np.stack(smooth))
            print(f"  direct vs crop_resize: mean |diff| {diff.mean():.2f}/255, "
                  f"{(diff.max(axis=-1) > 32).mean() * 100:.1f}% of pixels differ by > 32")
        vec = np.stack([render_vector_baseline(prims, agents, i, config).image for i in range(n)])
        ras = np.stack([render_raster(layer, agents, i, config).image for i in range(n)])
        road_agree = ((vec.max(axis=-1) > 0) == (ras.max(axis=-1) > 0)).mean()
        print(f"  vector baseline vs static crop: non-black pixel masks agree on {road_agree * 100:.1f}%")


def layer_sizes(data: Path, tmp: Path) -> None:
    """Static-layer size of every NGSIM map id, from the first scenario of each (they share the map)."""
    first: dict[str, Path] = {}
    for f in sorted(data.glob("*.xml.gz")):
        first.setdefault(f.name.rsplit("_", 2)[0], f)
    config = RasterConfig()
    for map_id, f in sorted(first.items()):
        area = import_commonroad([f], tmp / map_id)[0]
        graph = parse_lane_graph_json(area.map_path.read_bytes())
        start = time.perf_counter()
        layer = render_static_layer(graph, config)
        render_s = time.perf_counter() - start
        blob = layer.to_bytes()
        start = time.perf_counter()
        StaticLayer.from_bytes(blob)
        load_s = time.perf_counter() - start
        h, w = layer.image.shape[:2]
        print(f"  {map_id}: {w} x {h} px ({w * 0.1:.0f} m x {h * 0.1:.0f} m), {layer.nbytes / 1e6:.1f} MB in "
              f"memory, {len(blob) / 1e6:.2f} MB as bytes; render {render_s * 1e3:.0f} ms, load {load_s * 1e3:.0f} ms")


# --- PNGs of real cases -------------------------------------------------------------------------------

def _heading_change(track: Track, i: int, j: int) -> float:
    """Largest absolute heading change from sample i within samples i..j, rad."""
    steps = [wrap_angle(float(d)) for d in np.diff(track.heading[i:j + 1])]
    return float(np.abs(np.cumsum(steps)).max()) if steps else 0.0


def find_cases(index: MapIndex, logs: list[dict[str, Track]]) -> dict[str, tuple[dict[str, Track], str, int]]:
    """(tracks, track id, timestamp) of a straight drive, a junction turn and a lane change, each from a
    different track. Windows are 5 s (50 samples at 10 Hz) and start 1 s in, so the history is full."""
    found: dict[str, tuple[dict[str, Track], str, int]] = {}
    used: set[str] = set()
    for tracks in logs:
        for track in tracks.values():
            if len(track) < 60 or str(track.type) != "vehicle" or track.track_id in used:
                continue
            speed = np.hypot(track.vx, track.vy)
            for i in range(10, len(track) - 50, 5):
                j = i + 50
                turn = _heading_change(track, i, j)
                mid = (i + j) // 2
                case = None
                if "junction_turn" not in found and turn >= np.radians(60) and \
                        index.junction_at(track.x[mid], track.y[mid]) is not None:
                    case = ("junction_turn", mid)  # half-way through the turn
                elif "straight" not in found and turn < np.radians(5) and speed[i:j].min() > 5.0 and \
                        not _in_junction(index, track, i, j) and _keeps_lane(index, track, i, j):
                    case = ("straight", i + 10)
                elif "lane_change" not in found and turn < np.radians(12):
                    switch = _lane_change_at(index, track, i, j)
                    if switch is not None:
                        case = ("lane_change", switch + 5)  # half a second after crossing into the new lane
                if case is not None:
                    found[case[0]] = (tracks, track.track_id, int(track.timestamps_ns[case[1]]))
                    used.add(track.track_id)
                    break
            if len(found) == 3:
                return found
    return found


def _sideways(track: Track, i: int, j: int) -> float:
    """Displacement from sample i to j across the heading at i (left positive), m."""
    h = track.heading[i]
    return float(-np.sin(h) * (track.x[j] - track.x[i]) + np.cos(h) * (track.y[j] - track.y[i]))


def _keeps_lane(index: MapIndex, track: Track, i: int, j: int) -> bool:
    """Within 1 m of one lane's centreline (or its successors') throughout samples i..j."""
    lane_id = None
    for k in range(i, j + 1, 5):
        m = index.nearest_lanes(track.x[k], track.y[k], track.heading[k], k=1)
        if not m or abs(m[0].lateral_m) > 1.0:
            return False
        if lane_id not in (None, m[0].lane_id) and m[0].lane_id not in index.graph.lanes[lane_id].successors:
            return False
        lane_id = m[0].lane_id
    return True


def _in_junction(index: MapIndex, track: Track, i: int, j: int) -> bool:
    return any(index.junction_at(track.x[k], track.y[k]) is not None for k in range(i, j + 1, 5))


def _lane_change_at(index: MapIndex, track: Track, i: int, j: int) -> int | None:
    """The sample where the track enters a same-direction neighbour of its starting lane, if its sideways
    move over the window is about one lane width and it stays out of junctions; else None."""
    a = index.nearest_lanes(track.x[i], track.y[i], track.heading[i], k=1)
    if not a or _in_junction(index, track, i, j):
        return None
    lane = index.graph.lanes[a[0].lane_id]
    neighbours = {lane.left_neighbor if lane.left_same_direction else None,
                  lane.right_neighbor if lane.right_same_direction else None} - {None}
    neighbours |= {s for nb in list(neighbours) for s in index.graph.lanes[nb].successors}
    if not 0.7 * lane.width_m <= abs(_sideways(track, i, j)) <= 1.3 * lane.width_m:
        return None
    for k in range(i, j + 1):
        b = index.nearest_lanes(track.x[k], track.y[k], track.heading[k], k=1)
        if b and b[0].lane_id in neighbours:
            return k
    return None


def write_pngs(out_dir: Path, graph: LaneGraph, logs: list[dict[str, Track]]) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    prims = map_primitives(graph)
    cases = find_cases(MapIndex(graph), logs)
    for name in ("straight", "junction_turn", "lane_change"):
        if name not in cases:
            print(f"  no {name} found in these logs")
            continue
        tracks, track_id, ts = cases[name]
        for out in (224, 400):
            config = RasterConfig(output_px=out)
            agents = agents_from_tracks(tracks, ts, config.history_s, config.step_s, config.max_gap_s)
            raster = render_raster(render_static_layer(prims, config), agents, agents.index(track_id), config)
            path = out_dir / f"{name}_{out}.png"
            cv2.imwrite(str(path), raster.image)
        t = tracks[track_id]
        k = int(np.searchsorted(t.timestamps_ns, ts))
        print(f"  {path.parent / name}_{{224,400}}.png: track {track_id} at t={ts / 1e9:.1f} s, "
              f"heading {np.degrees(t.heading[k]):.0f} deg, speed {np.hypot(t.vx[k], t.vy[k]):.1f} m/s, "
              f"{len(agents.track_ids)} agents in the frame")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--seconds", type=float, default=2.0, help="timing per measurement")
    parser.add_argument("--png", type=Path, default=None, help="write example rasters here")
    args = parser.parse_args()
    pin_one_core()
    print(f"machine: {describe()}; OpenCV {cv2.__version__}, {cv2.getNumThreads()} thread")
    config = RasterConfig()
    print("config:", {k: v for k, v in dataclasses.asdict(config).items() if not k.endswith("_bgr")})
    with tempfile.TemporaryDirectory() as tmp:
        map_id, graph, logs = load_area(args.data, Path(tmp))
        agents = busiest_scene(logs[0], config)
        print(f"scene: {map_id}, {len(agents.track_ids)} agents x {agents.history_steps} history samples")
        bench(graph, agents, args.seconds)
        if args.data.is_dir():
            print("static layers (0.1 m/px):")
            layer_sizes(args.data, Path(tmp) / "layers")
        if args.png is not None:
            print(f"PNGs from {map_id}:")
            write_pngs(args.png, graph, logs)


if __name__ == "__main__":
    main()
