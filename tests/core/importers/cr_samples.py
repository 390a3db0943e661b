"""Small CommonRoad 2020a scenarios written from Python, for importer tests that need no shared data."""

from __future__ import annotations

import gzip
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Obs:
    id: str
    type: str = "car"
    length: float = 4.5
    width: float = 1.8
    # (time step, x, y, orientation, velocity); the first is the initial state
    states: list[tuple[int, float, float, float, float]] = field(default_factory=list)


def straight_obstacle(oid: str, x0: float, y0: float, speed: float, steps: range, **kw) -> Obs:
    return Obs(oid, states=[(k, x0 + speed * 0.1 * k, y0, 0.0, speed) for k in steps], **kw)


def scenario_xml(
    benchmark_id: str,
    obstacles: list[Obs],
    offset: tuple[float, float] = (0.0, 0.0),
    lanelet_ids: tuple[str, str] = ("10", "11"),
    bend_m: float = 0.0,
) -> bytes:
    """Two consecutive 50 m lanelets along +x, every coordinate shifted by `offset` (the obstacles'
    states are given in the unshifted frame and shifted too). `bend_m` moves one bound point."""
    dx, dy = offset
    a, b = lanelet_ids

    def pt(x: float, y: float) -> str:
        return f"<point><x>{x + dx:.4f}</x><y>{y + dy:.4f}</y></point>"

    lanelets = f"""
  <lanelet id="{a}">
    <leftBound>{pt(0, 1.75)}{pt(25, 1.75 + bend_m)}{pt(50, 1.75)}</leftBound>
    <rightBound>{pt(0, -1.75)}{pt(25, -1.75)}{pt(50, -1.75)}</rightBound>
    <successor ref="{b}"/>
    <laneletType>urban</laneletType>
  </lanelet>
  <lanelet id="{b}">
    <leftBound>{pt(50, 1.75)}{pt(100, 1.75)}</leftBound>
    <rightBound>{pt(50, -1.75)}{pt(100, -1.75)}</rightBound>
    <predecessor ref="{a}"/>
    <laneletType>urban</laneletType>
  </lanelet>"""
    body = []
    for o in obstacles:
        (k0, x0, y0, h0, v0), *rest = o.states
        states = "".join(
            f"<state><position>{pt(x, y)}</position><orientation><exact>{h}</exact></orientation>"
            f"<time><exact>{k}</exact></time><velocity><exact>{v}</exact></velocity></state>"
            for k, x, y, h, v in rest
        )
        body.append(f"""
  <dynamicObstacle id="{o.id}">
    <type>{o.type}</type>
    <shape><rectangle><length>{o.length}</length><width>{o.width}</width></rectangle></shape>
    <initialState><position>{pt(x0, y0)}</position><orientation><exact>{h0}</exact></orientation>
      <time><exact>{k0}</exact></time><velocity><exact>{v0}</exact></velocity></initialState>
    <trajectory>{states}</trajectory>
  </dynamicObstacle>""")
    ego = f"""
  <planningProblem id="999"><initialState><position>{pt(1, 0)}</position>
    <velocity><exact>5</exact></velocity><orientation><exact>0</exact></orientation>
    <time><exact>0</exact></time></initialState></planningProblem>"""
    return (
        f'<?xml version="1.0" ?>\n<commonRoad benchmarkID="{benchmark_id}" commonRoadVersion="2020a" '
        f'timeStepSize="0.1">{lanelets}{"".join(body)}{ego}\n</commonRoad>\n'
    ).encode()


def write_scenario(directory: Path, benchmark_id: str, *args, gz: bool = True, **kwargs) -> Path:
    data = scenario_xml(benchmark_id, *args, **kwargs)
    path = directory / (f"{benchmark_id}.xml.gz" if gz else f"{benchmark_id}.xml")
    path.write_bytes(gzip.compress(data, mtime=0) if gz else data)
    return path
