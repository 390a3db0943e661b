"""Read the parts of a CommonRoad 2020a scenario that become a drive log: lanelet bounds (for alignment)
and dynamic obstacles with their states. The lane graph itself is parsed by core.maps.commonroad.

iterparse clears each finished top-level element, so the element tree never holds more than one
lanelet or obstacle; the decompressed text is held whole, capped in size by core.maps.xml_input.
"""

from __future__ import annotations

import io
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import ImportDataError, MapImportError
from core.logs.contract import ObstacleType
from core.maps.xml_input import GZIP_MAGIC, gunzip_bounded

# CommonRoad 2020a obstacle types. Motor vehicles of every kind become VEHICLE because the prediction
# models distinguish road users by how they move, not by body style.
_TYPE_MAP = {
    "car": ObstacleType.VEHICLE,
    "truck": ObstacleType.VEHICLE,
    "bus": ObstacleType.VEHICLE,
    "taxi": ObstacleType.VEHICLE,
    "motorcycle": ObstacleType.VEHICLE,
    "priorityVehicle": ObstacleType.VEHICLE,
    "parkedVehicle": ObstacleType.VEHICLE,
    "pedestrian": ObstacleType.PEDESTRIAN,
    "bicycle": ObstacleType.BICYCLE,
}


# Benchmark ids become file names, so they are held to a safe alphabet (no separators, no leading dot).
_BENCHMARK_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")


@dataclass(slots=True)
class CrObstacle:
    """A dynamic obstacle; arrays are sorted by time step and the initial state is the first row."""

    id: str
    type: ObstacleType
    length_m: float
    width_m: float
    steps: np.ndarray  # (N,) int64 time step indices
    xy: np.ndarray  # (N, 2) float64, scenario frame
    orientation: np.ndarray  # (N,) rad
    speed_mps: np.ndarray  # (N,) signed speed along the heading, as CommonRoad defines velocity


@dataclass(slots=True)
class CrScenario:
    source: Path
    benchmark_id: str
    time_step_s: float
    lanelet_points: dict[str, np.ndarray]  # lanelet id -> (M, 2) left bound then right bound points
    obstacles: list[CrObstacle]
    raw: bytes  # the file as read, for the map parser

    @property
    def map_id(self) -> str:
        return map_id_of(self.benchmark_id, self.source)


def map_id_of(benchmark_id: str, source: Path | None = None) -> str:
    """`USA_Lanker-2_10_T-1` -> `USA_Lanker-2`: the last two parts name the scenario and planning task."""
    parts = benchmark_id.rsplit("_", 2)
    if len(parts) != 3 or not all(parts):
        raise ImportDataError(
            "benchmark id does not have the form <map id>_<scenario>_<task>",
            file=str(source) if source else None,
            benchmark_id=benchmark_id,
        )
    return parts[0]


def read_scenario(path: Path) -> CrScenario:
    raw = Path(path).read_bytes()
    try:
        # Bounded: scenario files may be uploads, and a gzip bomb must not exhaust memory.
        data = gunzip_bounded(raw) if raw[:2] == GZIP_MAGIC else raw
    except MapImportError as exc:
        raise ImportDataError(exc.message, file=str(path), **exc.where) from exc
    try:
        return _parse(path, data, raw)
    except ET.ParseError as exc:
        raise ImportDataError(f"not well-formed XML: {exc}", file=str(path)) from exc


def _parse(path: Path, data: bytes, raw: bytes) -> CrScenario:
    benchmark_id = ""
    time_step_s = 0.0
    lanelets: dict[str, np.ndarray] = {}
    obstacles: list[CrObstacle] = []
    depth = 0
    root: ET.Element | None = None
    for event, elem in ET.iterparse(io.BytesIO(data), events=("start", "end")):
        if event == "start":
            depth += 1
            if depth == 1:
                root = elem
                if elem.tag != "commonRoad":
                    raise ImportDataError("root element is not <commonRoad>", file=str(path), tag=elem.tag)
                benchmark_id = elem.get("benchmarkID", "")
                time_step_s = _float_attr(elem, "timeStepSize", path)
            continue
        depth -= 1
        if depth != 1:
            continue
        if elem.tag == "lanelet":
            lanelets[_required_attr(elem, "id", path)] = _lanelet_points(elem, path)
        elif elem.tag == "dynamicObstacle":
            obstacles.append(_obstacle(elem, path))
        if root is not None:
            # Top-level elements are done with; dropping them keeps memory flat on long files.
            root.clear()
    if not _BENCHMARK_ID.fullmatch(benchmark_id):
        raise ImportDataError("missing or unsafe benchmarkID on <commonRoad>", file=str(path), value=benchmark_id)
    map_id_of(benchmark_id, path)
    if time_step_s <= 0:
        raise ImportDataError("timeStepSize must be positive", file=str(path), value=time_step_s)
    return CrScenario(path, benchmark_id, time_step_s, lanelets, obstacles, raw)


def _lanelet_points(elem: ET.Element, path: Path) -> np.ndarray:
    pts = []
    for bound in ("leftBound", "rightBound"):
        b = elem.find(bound)
        if b is None:
            raise ImportDataError(f"lanelet without <{bound}>", file=str(path), lanelet=elem.get("id"))
        pts.extend(_point(p, path) for p in b.findall("point"))
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2)


def _obstacle(elem: ET.Element, path: Path) -> CrObstacle:
    oid = _required_attr(elem, "id", path)
    where = {"file": str(path), "obstacle": oid}
    type_text = (elem.findtext("type") or "").strip()
    length, width = _shape_extent(elem.find("shape"), where)
    state_elems = []
    initial = elem.find("initialState")
    if initial is None:
        raise ImportDataError("dynamic obstacle without <initialState>", **where)
    state_elems.append(initial)
    traj = elem.find("trajectory")
    if traj is not None:
        state_elems.extend(traj.findall("state"))
    rows = [_state(s, where) for s in state_elems]
    rows.sort(key=lambda r: r[0])
    steps = np.array([r[0] for r in rows], dtype=np.int64)
    if np.any(np.diff(steps) <= 0):
        raise ImportDataError("two states share a time step", **where)
    arr = np.array([r[1:] for r in rows], dtype=np.float64)
    return CrObstacle(
        id=oid,
        type=_TYPE_MAP.get(type_text, ObstacleType.UNKNOWN),
        length_m=length,
        width_m=width,
        steps=steps,
        xy=arr[:, 0:2].copy(),
        orientation=arr[:, 2].copy(),
        speed_mps=arr[:, 3].copy(),
    )


def _shape_extent(shape: ET.Element | None, where: dict) -> tuple[float, float]:
    if shape is None:
        raise ImportDataError("dynamic obstacle without <shape>", **where)
    rect = shape.find("rectangle")
    if rect is not None:
        return _float_text(rect, "length", where), _float_text(rect, "width", where)
    circle = shape.find("circle")
    if circle is not None:
        d = 2.0 * _float_text(circle, "radius", where)
        return d, d
    raise ImportDataError("unsupported obstacle shape (rectangle or circle expected)", **where)


def _state(s: ET.Element, where: dict) -> tuple[int, float, float, float, float]:
    point = s.find("position/point")
    if point is None:
        # Uncertain positions (a shape instead of a point) carry no single track position.
        raise ImportDataError("state position is not a point", **where)
    x, y = _point(point, where["file"])
    step = _value(s, "time", where)
    if step != int(step) or step < 0:
        raise ImportDataError("state time is not a non-negative integer step", **where, time=step)
    return int(step), x, y, _value(s, "orientation", where), _value(s, "velocity", where)


def _value(s: ET.Element, name: str, where: dict) -> float:
    """An <exact> value, or the middle of an interval where the source is uncertain."""
    e = s.find(name)
    if e is None:
        raise ImportDataError(f"state without <{name}>", **where)
    exact = e.findtext("exact")
    if exact is not None:
        return _to_float(exact, name, where)
    lo, hi = e.findtext("intervalStart"), e.findtext("intervalEnd")
    if lo is not None and hi is not None:
        return 0.5 * (_to_float(lo, name, where) + _to_float(hi, name, where))
    raise ImportDataError(f"<{name}> has neither <exact> nor an interval", **where)


def _point(p: ET.Element, file: Path | str) -> tuple[float, float]:
    where = {"file": str(file)}
    return _float_text(p, "x", where), _float_text(p, "y", where)


def _float_text(e: ET.Element, child: str, where: dict) -> float:
    text = e.findtext(child)
    if text is None:
        raise ImportDataError(f"missing <{child}>", **where, element=e.tag)
    return _to_float(text, child, where)


def _to_float(text: str, name: str, where: dict) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ImportDataError(f"<{name}> is not a number", **where, value=text.strip()) from None
    if not math.isfinite(v):
        raise ImportDataError(f"<{name}> is not finite", **where, value=text.strip())
    return v


def _float_attr(e: ET.Element, name: str, path: Path) -> float:
    return _to_float(e.get(name, ""), name, {"file": str(path)})


def _required_attr(e: ET.Element, name: str, path: Path) -> str:
    v = e.get(name)
    if not v:
        raise ImportDataError(f"<{e.tag}> without {name}", file=str(path))
    return v
