"""A four-way intersection as a Lanelet2 OSM map, generated as text (no binary fixtures), and drive logs
of vehicles going through it.

Four arms, one lane each way (right-hand traffic, 3.5 m). Each arm's incoming lanelet ends 10 m before
the centre, and 12 connecting lanelets (straight, left and right from every arm) cross the box
|x|, |y| < 10 to the other arms' outgoing lanelets. Connectors carry `turn_direction` unless asked not
to. The map is built for the east-bound arm and turned by quarter turns for the others. With `rules`,
each incoming lanelet has a stop line 1 m before its end (59 m along it) under an all-way stop, traffic
lights, or right of way for the east-west road.
"""

from __future__ import annotations

import math

import numpy as np

from core.logs.contract import DriveLog, LogMetadata, Obstacle, ObstacleType, PerceptionFrame
from core.maps.model import LaneGraph
from core.sim.paths import route_path

W = 3.5  # lane width
BOX = 10.0  # half size of the intersection box
ARM = 70.0  # where the arms end
ARMS = ("e", "n", "w", "s")  # the direction each arm's traffic heads to, a quarter turn apart


def _arc(centre: tuple[float, float], radius: float, start_deg: float, end_deg: float, n: int = 9) -> list:
    a = np.deg2rad(np.linspace(start_deg, end_deg, n))
    return list(zip(centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), strict=True))


# The east-bound arm: coming from the west, driving +x in y in [-W, 0]. Left bound, then right bound.
_BASE = {
    "in": ([(-ARM, 0.0), (-BOX, 0.0)], [(-ARM, -W), (-BOX, -W)]),
    "out": ([(BOX, 0.0), (ARM, 0.0)], [(BOX, -W), (ARM, -W)]),
    "straight": ([(-BOX, 0.0), (BOX, 0.0)], [(-BOX, -W), (BOX, -W)]),
    # Left turn onto the north-bound outgoing lane (x in [0, W], heading +y): arcs around (-BOX, BOX).
    "left": (_arc((-BOX, BOX), BOX, -90, 0), _arc((-BOX, BOX), BOX + W, -90, 0)),
    # Right turn onto the south-bound outgoing lane (x in [-W, 0], heading -y): arcs around (-BOX, -BOX).
    "right": (_arc((-BOX, -BOX), BOX, 90, 0), _arc((-BOX, -BOX), BOX - W, 90, 0)),
}
# Which arm a turn leaves by, in quarter turns from the arm it came from.
_TURNS = {"straight": 0, "left": 1, "right": 3}


def _turned(points: list, quarter_turns: int) -> list[tuple[float, float]]:
    c, s = round(math.cos(quarter_turns * math.pi / 2)), round(math.sin(quarter_turns * math.pi / 2))
    return [(round(float(c * x - s * y), 6), round(float(s * x + c * y), 6)) for x, y in points]


STOP_LINE = ([(-BOX - 1.0, 0.0), (-BOX - 1.0, -W)], 59.0)  # across the east-bound incoming lanelet, s_m


def intersection_osm(turn_tags: bool = True, rules: str | None = None) -> bytes:
    """`rules`: None, "all_way_stop", "traffic_light" or "right_of_way"."""
    nodes: dict[tuple[float, float], str] = {}
    ways: list[tuple[str, list[str]]] = []
    relations: list[str] = []

    def way(points: list) -> str:
        refs = []
        for p in points:
            refs.append(nodes.setdefault(p, f"n{len(nodes) + 1}"))
        way_id = f"w{len(ways) + 1}"
        ways.append((way_id, refs))
        return way_id

    stop_lines = [way(_turned(STOP_LINE[0], k)) for k in range(4)] if rules else []
    for k, arm in enumerate(ARMS):
        for kind, (left, right) in _BASE.items():
            lanelet = f"{arm}-{kind}"
            tags = {"type": "lanelet", "subtype": "road"}
            if kind in _TURNS and turn_tags:
                tags["turn_direction"] = kind
            members = (f'<member type="way" ref="{way(_turned(left, k))}" role="left"/>'
                       f'<member type="way" ref="{way(_turned(right, k))}" role="right"/>')
            if rules and kind == "in":
                element = "rule-" + (arm if rules == "traffic_light" else rules)
                members += f'<member type="relation" ref="{element}" role="regulatory_element"/>'
            relations.append(f'<relation id="{lanelet}">{members}'
                             + "".join(f'<tag k="{a}" v="{b}"/>' for a, b in tags.items()) + "</relation>")
    relations += _rule_relations(rules, stop_lines)
    parts = ['<?xml version="1.0"?><osm version="0.6" generator="fleetcast-test">']
    for (x, y), node_id in nodes.items():
        parts.append(f'<node id="{node_id}" lat="0" lon="0"><tag k="local_x" v="{x!r}"/>'
                     f'<tag k="local_y" v="{y!r}"/></node>')
    for way_id, refs in ways:
        parts.append(f'<way id="{way_id}">' + "".join(f'<nd ref="{r}"/>' for r in refs) + "</way>")
    return ("".join(parts) + "".join(relations) + "</osm>").encode()


def _rule_relations(rules: str | None, stop_lines: list[str]) -> list[str]:
    def relation(element: str, subtype: str, members: list[tuple[str, str, str]]) -> str:
        body = "".join(f'<member type="{t}" ref="{r}" role="{role}"/>' for t, r, role in members)
        return (f'<relation id="{element}">{body}<tag k="type" v="regulatory_element"/>'
                f'<tag k="subtype" v="{subtype}"/></relation>')

    if rules == "all_way_stop":
        return [relation("rule-all_way_stop", "all_way_stop",
                         [("relation", f"{arm}-in", "yield") for arm in ARMS]
                         + [("way", line, "ref_line") for line in stop_lines])]
    if rules == "traffic_light":
        return [relation(f"rule-{arm}", "traffic_light", [("way", line, "ref_line")])
                for arm, line in zip(ARMS, stop_lines, strict=True)]
    if rules == "right_of_way":
        return [relation("rule-right_of_way", "right_of_way",
                         [("relation", "e-in", "right_of_way"), ("relation", "w-in", "right_of_way"),
                          ("relation", "n-in", "yield"), ("relation", "s-in", "yield"),
                          ("way", stop_lines[1], "ref_line"), ("way", stop_lines[3], "ref_line")])]
    return []


def route(arm: str, turn: str) -> list[str]:
    """Lanelet ids from an arm's incoming lanelet through a turn to the outgoing lanelet it leads to."""
    out = ARMS[(ARMS.index(arm) + _TURNS[turn]) % 4]
    return [f"{arm}-in", f"{arm}-{turn}", f"{out}-out"]


def intersection_log(graph: LaneGraph, seed: int, seconds: float = 40.0, road_test_id: str = "rt") -> DriveLog:
    """Vehicles entering from every arm in turn, each taking a seeded random turn at 6-9 m/s."""
    rng = np.random.default_rng(seed)
    frames = [PerceptionFrame(1_700_000_000_000_000_000 + seed * 10**12 + k * 100_000_000, [])
              for k in range(int(seconds * 10))]
    for i in range(int(seconds / 2.5)):
        arm, turn = ARMS[i % 4], ("straight", "left", "right")[rng.integers(3)]
        path = route_path(graph, route(arm, turn))
        speed, start = rng.uniform(6.0, 9.0), int(i * 25)
        for k in range(start, len(frames)):
            s = (k - start) * 0.1 * speed
            if s > path.length_m:
                break
            (xy,), (h,) = path.at(np.array([s]))
            frames[k].obstacles.append(Obstacle(f"car-{i}", ObstacleType.VEHICLE, float(xy[0]), float(xy[1]), float(h),
                                                speed * math.cos(h), speed * math.sin(h), 4.5, 1.8))
    return DriveLog(frames, LogMetadata(road_test_id=road_test_id, vehicle_id="v1", area="crossing"))
