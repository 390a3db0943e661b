"""Lanelet2 regulatory elements as lane regulations: the rule a lanelet's traffic meets and where its
stop line crosses the lane (docs/map-format.md, "Lanelet2").

- `traffic_light` → "traffic_light" on every lanelet that refers to the element, at its `ref_line`.
- `traffic_sign` whose sign says stop (or yield) → "stop" (or "yield") on the lanelets that refer to it.
- `right_of_way` → "yield" on its `yield` lanelets, at its `ref_line`; "priority" on its `right_of_way`
  lanelets, at their end.
- `all_way_stop` → "all_way_stop" on its `yield` lanelets, each at its own `ref_line` (the n-th line
  for the n-th lanelet where the counts match, else the line that crosses the lanelet).

A stop line that does not cross the lane, or no line, puts the rule at the lanelet's end, as Lanelet2
does. What cannot be placed (an unknown lanelet or way, a sign that is not understood) is left out and
listed in the import report, or, strict, rejects the map. Other subtypes (speed limits) are ignored.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import shapely
from shapely.geometry import LineString

from core.errors import MapImportError
from core.maps.import_options import ImportReport
from core.maps.model import Lane, Regulation
from core.maps.osm import node_coords, osm_tags

# Traffic-sign codes (Lanelet2's `subtype` or `sign_type` of the sign), by country prefix as Lanelet2 writes them.
STOP_SIGNS = {"de206", "usr1-1", "r1-1", "stop"}
YIELD_SIGNS = {"de205", "usr1-2", "r1-2", "yield", "give_way"}
_OFF_LANE_M = 5.0  # a stop line farther than this from a lane's centerline does not belong to it


def read_regulations(root: ET.Element, lanes: dict[str, Lane], referring: dict[str, list[str]],
                     ways: dict[str, list[str]], xy: dict[str, np.ndarray], strict: bool,
                     report: ImportReport) -> None:
    """Add each regulatory element's rules to `lanes`; `referring` maps an element id to the lanelets
    that list it as their `regulatory_element` member."""
    way_tags = {w.get("id", ""): osm_tags(w) for w in root.findall("way")}
    for relation in root.findall("relation"):
        tags = osm_tags(relation)
        if tags.get("type") != "regulatory_element":
            continue
        element_id = relation.get("id", "")
        members = _members(relation)
        kind_by_lane = _rules(element_id, tags, members, referring.get(element_id, []), way_tags, strict, report)
        lines = [ways[w] for w in members.get("ref_line", []) if w in ways]
        missing = [w for w in members.get("ref_line", []) if w not in ways]
        for w in missing:
            _problem(strict, report, element_id, f"ref_line way {w} is unknown: its lanelets stop at their end")
        yields = members.get("yield", [])
        for lane_id, kind in kind_by_lane:
            lane = lanes.get(lane_id)
            if lane is None:
                _problem(strict, report, element_id, f"refers to lanelet {lane_id}, which is not in the map")
                continue
            line = lines[yields.index(lane_id)] if (kind == "all_way_stop" and len(lines) == len(yields)
                                                    and lane_id in yields) else None
            candidates = [line] if line is not None else ([] if kind == "priority" else lines)
            s_m = _stop_s(lane, [node_coords(c, xy) for c in candidates])
            if s_m is None:
                s_m = _length(lane)
                if candidates:
                    report.repair("regulatory_element", element_id,
                                  f"no stop line of it crosses lanelet {lane_id}: the rule is at the lanelet's end")
            lane.regulations.append(Regulation(element_id, kind, float(s_m)))
    for lane in lanes.values():
        lane.regulations.sort(key=lambda r: (r.s_m, r.id))


def _rules(element_id: str, tags: dict[str, str], members: dict[str, list[str]], referring: list[str],
           way_tags: dict[str, dict[str, str]], strict: bool, report: ImportReport) -> list[tuple[str, str]]:
    """(lanelet id, kind) pairs of one element."""
    subtype = tags.get("subtype", "")
    if subtype == "traffic_light":
        return [(lane_id, "traffic_light") for lane_id in referring]
    if subtype == "traffic_sign":
        signs = {tags.get("sign_type", "").lower()} | {
            (way_tags.get(w, {}).get("subtype") or way_tags.get(w, {}).get("sign_type") or "").lower()
            for w in members.get("refers", [])}
        kind = "stop" if signs & STOP_SIGNS else "yield" if signs & YIELD_SIGNS else None
        if kind is None:
            if referring:
                report.repair("regulatory_element", element_id,
                              f"traffic sign {', '.join(sorted(s for s in signs if s)) or '(untyped)'} is not a stop "
                              "or yield sign: left out")
            return []
        return [(lane_id, kind) for lane_id in referring]
    if subtype == "right_of_way":
        return ([(lane_id, "yield") for lane_id in members.get("yield", [])]
                + [(lane_id, "priority") for lane_id in members.get("right_of_way", [])])
    if subtype == "all_way_stop":
        return [(lane_id, "all_way_stop") for lane_id in members.get("yield", [])]
    return []


def _problem(strict: bool, report: ImportReport, element_id: str, what: str) -> None:
    if strict:
        raise MapImportError(f"regulatory element {what}", regulatory_element=element_id)
    report.repair("regulatory_element", element_id, what)


def _stop_s(lane: Lane, lines: list[np.ndarray]) -> float | None:
    """Arclength along the lane's centerline where the first of `lines` that crosses it (or lies within
    _OFF_LANE_M of it) does, or None."""
    centerline = LineString(lane.centerline)
    best = None
    for points in lines:
        if len(points) < 2:
            continue
        line = LineString(points)
        if shapely.distance(centerline, line) > _OFF_LANE_M:
            continue
        crossing = shapely.intersection(centerline, line)
        anchor = crossing if not crossing.is_empty else shapely.shortest_line(line, centerline)
        s = float(centerline.project(shapely.centroid(anchor)))
        best = s if best is None else min(best, s)
    return best


def _length(lane: Lane) -> float:
    return float(LineString(lane.centerline).length)


def _members(relation: ET.Element) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for m in relation.findall("member"):
        out.setdefault(m.get("role", ""), []).append(m.get("ref", ""))
    return out


