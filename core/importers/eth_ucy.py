"""Import ETH/UCY pedestrian scenes (whitespace text: frame_id, ped_id, x, y in metres) as drive logs.

One log per scene file, `<out_dir>/<file stem>.mcap`, every person a pedestrian obstacle. The files are
annotated every 0.4 s (frame ids 10 apart); Fleetcast's features and labels work at 0.1 s, so each
track is resampled by linear interpolation between consecutive annotations, and never across a gap
longer than one annotated interval (the person was not annotated there; bridging would invent a path).

Velocity is the backward finite difference of the resampled positions and heading its direction: a
tracker on board knows only the past, and a central difference would put the next annotation (up to
0.4 s ahead) into the state of an annotated instant. Below MIN_HEADING_SPEED the direction of motion
is annotation noise, so the last heading is held (0 before a person first moves).

Every file is parsed and every log built and validated before the first one is written, and each log
is written atomically, so bad input leaves `out_dir` as it was.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.checks import number
from core.errors import ConfigError, ImportDataError
from core.logs.contract import DriveLog, LogMetadata, Obstacle, ObstacleType, PerceptionFrame
from core.logs.validate import DEFAULT_TOPICS, validate_log
from core.logs.writer import write_log


@dataclass(frozen=True, slots=True)
class EthUcyConfig:
    annotated_interval_s: float = 0.4  # between annotated frames (data/README.md)
    frame_id_step: int = 10  # frame ids between annotated frames
    step_s: float = 0.1  # output sampling: the features' and labels' step
    length_m: float = 0.5  # no extents in the data; a person's footprint
    width_m: float = 0.5
    min_heading_speed_mps: float = 0.2

    def __post_init__(self) -> None:
        s = "import.eth_ucy"
        number(s, "annotated_interval_s", self.annotated_interval_s, 0.0, 10.0, open_lo=True)
        number(s, "frame_id_step", self.frame_id_step, 1, 10**6, integer=True)
        number(s, "step_s", self.step_s, 0.0, 10.0, open_lo=True)
        number(s, "length_m", self.length_m, 0.0, 100.0, open_lo=True)
        number(s, "width_m", self.width_m, 0.0, 100.0, open_lo=True)
        number(s, "min_heading_speed_mps", self.min_heading_speed_mps, 0.0, 100.0)
        ratio = self.annotated_interval_s / self.step_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError("annotated_interval_s must be a whole number of step_s", section=s,
                              annotated_interval_s=self.annotated_interval_s, step_s=self.step_s)

    @property
    def substeps(self) -> int:
        return int(round(self.annotated_interval_s / self.step_s))


@dataclass(frozen=True, slots=True)
class ImportedScene:
    scene: str  # file stem; also the log's road_test_id and area
    source: Path
    log_path: Path
    n_tracks: int
    n_annotations: int  # input rows
    n_samples: int  # obstacle samples after resampling
    n_frames: int


@dataclass(frozen=True, slots=True)
class _Annotations:
    """One file's rows: annotated-frame index from the file's first frame, person id, position."""

    source: Path
    knot: np.ndarray  # (N,) int64
    ped: np.ndarray  # (N,) int64
    xy: np.ndarray  # (N, 2) float64


def import_eth_ucy(files: Iterable[Path | str], out_dir: Path | str, encoding: str = "json",
                   config: EthUcyConfig = EthUcyConfig()) -> list[ImportedScene]:
    """Import scene files into `out_dir/<stem>.mcap`, one log per file, sorted by scene name."""
    if encoding not in ("json", "protobuf"):
        raise ConfigError("log encoding must be 'json' or 'protobuf'", encoding=encoding)
    sources = sorted((Path(f) for f in files), key=lambda p: p.stem)
    for a, b in zip(sources, sources[1:], strict=False):
        if a.stem == b.stem:
            raise ImportDataError("two files would import as the same scene", file=str(b), other_file=str(a))
    plans = []
    for source in sources:
        annotations = read_annotations(source, config)
        log = scene_to_log(annotations, config)
        # The writer validates too, but only once writing has begun; bad input must fail before that.
        validate_log(log, DEFAULT_TOPICS, file=str(source))
        plans.append((annotations, log))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenes = []
    for annotations, log in plans:
        path = out / f"{annotations.source.stem}.mcap"
        write_log(path, log, encoding=encoding)
        scenes.append(ImportedScene(annotations.source.stem, annotations.source, path,
                                    n_tracks=len(np.unique(annotations.ped)), n_annotations=len(annotations.knot),
                                    n_samples=sum(len(f.obstacles) for f in log.frames), n_frames=len(log.frames)))
    return scenes


def read_annotations(path: Path, config: EthUcyConfig = EthUcyConfig()) -> _Annotations:
    """Parse one file; ImportDataError names the file and 1-based line of the first bad row."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ImportDataError(f"cannot read scene file: {exc}", file=str(path)) from exc
    rows, lines = [], []
    for lineno, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 4:
            raise ImportDataError(f"expected 4 columns (frame_id ped_id x y), found {len(fields)}",
                                  file=str(path), line=lineno)
        try:
            values = [float(v) for v in fields]
        except ValueError as exc:
            raise ImportDataError(f"not a number: {exc}", file=str(path), line=lineno) from exc
        if not all(math.isfinite(v) for v in values):
            raise ImportDataError("numbers must be finite", file=str(path), line=lineno)
        frame, ped = values[0], values[1]
        if frame != int(frame) or frame < 0 or ped != int(ped):
            raise ImportDataError("frame_id must be a non-negative integer and ped_id an integer",
                                  file=str(path), line=lineno, frame_id=fields[0], ped_id=fields[1])
        rows.append(values)
        lines.append(lineno)
    if not rows:
        raise ImportDataError("scene file has no annotations", file=str(path))
    table = np.asarray(rows, dtype=np.float64)
    line_of = np.asarray(lines)
    frame = table[:, 0].astype(np.int64)
    ped = table[:, 1].astype(np.int64)
    off_grid = np.flatnonzero((frame - frame.min()) % config.frame_id_step != 0)
    if len(off_grid):
        i = off_grid[0]
        raise ImportDataError(f"frame_id is not on the annotation grid (every {config.frame_id_step} frames from "
                              f"{frame.min()})", file=str(path), line=int(line_of[i]), frame_id=int(frame[i]))
    order = np.lexsort((frame, ped))
    same = np.flatnonzero((np.diff(frame[order]) == 0) & (np.diff(ped[order]) == 0))
    if len(same):
        a, b = sorted((int(line_of[order[same[0]]]), int(line_of[order[same[0] + 1]])))
        raise ImportDataError("person annotated twice in one frame", file=str(path), line=b, first_line=a,
                              frame_id=int(frame[order[same[0]]]), ped_id=int(ped[order[same[0]]]))
    knot = (frame - frame.min()) // config.frame_id_step
    return _Annotations(path, knot[order], ped[order], table[order][:, 2:4].copy())


def scene_to_log(annotations: _Annotations, config: EthUcyConfig = EthUcyConfig()) -> DriveLog:
    """Every 0.1 s step from the scene's first to its last annotation is a frame (empty where nobody is
    annotated); timestamps start at 0 since the data carries no wall-clock time."""
    step_ns = int(round(config.step_s * 1e9))
    by_step: dict[int, list[Obstacle]] = {}
    bounds = np.flatnonzero(np.diff(annotations.ped) != 0) + 1
    for knots, xy, ped in zip(np.split(annotations.knot, bounds), np.split(annotations.xy, bounds),
                              np.split(annotations.ped, bounds), strict=True):
        steps, pos, vel, heading = resample_track(knots, xy, config)
        track_id = str(int(ped[0]))
        for k, step in enumerate(steps.tolist()):
            by_step.setdefault(step, []).append(Obstacle(
                track_id, ObstacleType.PEDESTRIAN, float(pos[k, 0]), float(pos[k, 1]), float(heading[k]),
                float(vel[k, 0]), float(vel[k, 1]), config.length_m, config.width_m))
    first, last = min(by_step), max(by_step)
    frames = [PerceptionFrame(k * step_ns, by_step.get(k, [])) for k in range(first, last + 1)]
    scene = annotations.source.stem
    return DriveLog(frames=frames, metadata=LogMetadata(road_test_id=scene, vehicle_id="eth-ucy", area=scene))


def resample_track(knots: np.ndarray, xy: np.ndarray,
                   config: EthUcyConfig = EthUcyConfig()) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One person's annotations (sorted annotated-frame indices, positions) at `step_s`.

    Returns output step indices (M,), positions (M, 2), velocities (M, 2) and headings (M,). Runs of
    annotations one interval apart are interpolated; a longer gap ends a run and nothing is emitted in it.
    """
    sub = config.substeps
    runs = np.split(np.arange(len(knots)), np.flatnonzero(np.diff(knots) != 1) + 1)
    steps, pos, vel = [], [], []
    for run in runs:
        k = knots[run]
        t = np.arange(k[0] * sub, k[-1] * sub + 1)
        p = np.stack([np.interp(t, k * sub, xy[run, 0]), np.interp(t, k * sub, xy[run, 1])], axis=1)
        v = np.zeros_like(p)
        if len(t) > 1:
            v[1:] = np.diff(p, axis=0) / config.step_s
            # The first sample has no past; it takes the next one's velocity rather than a made-up 0.
            v[0] = v[1]
        steps.append(t)
        pos.append(p)
        vel.append(v)
    velocity = np.concatenate(vel)
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    moving = np.flatnonzero(speed >= config.min_heading_speed_mps)
    heading = np.zeros(len(speed))
    if len(moving):
        direction = np.arctan2(velocity[moving, 1], velocity[moving, 0])
        # Hold the last direction of motion through slow samples (forward fill), 0 before the first.
        last = np.searchsorted(moving, np.arange(len(speed)), side="right") - 1
        heading = np.where(last >= 0, direction[np.maximum(last, 0)], 0.0)
    return np.concatenate(steps), np.concatenate(pos), velocity, heading
