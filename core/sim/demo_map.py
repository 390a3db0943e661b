"""The synthetic demo area: a signal-less 4-way junction of two roads with two lanes per direction,
whose west arm continues into a straight three-lanes-per-direction section.

Right-hand traffic, metres, junction centre at the origin. Lane ids say where a lane is:
`N_in_0` is the north arm's inner (leftmost) lane driving towards the junction, `N_out_1` its outer
lane driving away; `X_in_*` / `X_out_*` are the straight section west of the west arm (`X_in_2` is a
lane that ends, so traffic there has to merge; `X_out_2` is a lane that begins); `J_N0_E0` is the
junction lane from `N_in_0` to `E_out_0`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.maps.model import Crosswalk, Junction, Lane, LaneGraph

ARMS = ("N", "E", "S", "W")
# Unit vector from the junction centre along each arm.
_ARM_DIR = {"N": (0.0, 1.0), "E": (1.0, 0.0), "S": (0.0, -1.0), "W": (-1.0, 0.0)}
# Seen from a vehicle driving in on an arm: which arm is to its left, right and straight ahead.
LEFT_OF = {"N": "E", "E": "S", "S": "W", "W": "N"}
RIGHT_OF = {"N": "W", "E": "N", "S": "E", "W": "S"}
OPPOSITE = {"N": "S", "E": "W", "S": "N", "W": "E"}


@dataclass(frozen=True, slots=True)
class DemoMapConfig:
    lane_width_m: float = 3.5
    junction_half_size_m: float = 12.0  # the junction box is a square of twice this side
    arm_length_m: float = 150.0
    section_length_m: float = 250.0
    section_lanes: int = 3
    sample_spacing_m: float = 5.0  # centreline vertex spacing on straight lanes
    urban_speed_limit_mps: float = 13.9  # 50 km/h
    section_speed_limit_mps: float = 16.7  # 60 km/h
    crosswalk_gap_m: float = 1.0  # from the junction edge to the crosswalk
    crosswalk_width_m: float = 4.0
    sidewalk_m: float = 1.0  # crosswalks reach this far past the road edge


@dataclass(slots=True)
class DemoLayout:
    """The lane graph plus what the simulator needs to know about it by construction."""

    graph: LaneGraph
    config: DemoMapConfig
    # (arm, turn) -> junction lane ids; turn in "straight", "left", "right".
    connectors: dict[tuple[str, str], list[str]] = field(default_factory=dict)
    # Crosswalk id -> (curb point on one side, curb point on the other), both on the sidewalk.
    crossing_ends: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def stop_distance_m(self) -> float:
        """Distance from the junction centre at which vehicles stop, just before the crosswalk."""
        c = self.config
        return c.junction_half_size_m + c.crosswalk_gap_m + c.crosswalk_width_m + 1.0


def demo_map(config: DemoMapConfig = DemoMapConfig()) -> LaneGraph:
    return demo_layout(config).graph


def demo_layout(config: DemoMapConfig = DemoMapConfig()) -> DemoLayout:
    c = config
    lanes: dict[str, Lane] = {}
    h = c.junction_half_size_m
    for arm in ARMS:
        for i in range(2):
            lanes[f"{arm}_in_{i}"] = _straight(
                f"{arm}_in_{i}",
                _arm_point(arm, h + c.arm_length_m, "in", i, c),
                _arm_point(arm, h, "in", i, c),
                c,
                c.urban_speed_limit_mps,
            )
            lanes[f"{arm}_out_{i}"] = _straight(
                f"{arm}_out_{i}",
                _arm_point(arm, h, "out", i, c),
                _arm_point(arm, h + c.arm_length_m, "out", i, c),
                c,
                c.urban_speed_limit_mps,
            )
    x0, x1 = -(h + c.arm_length_m), -(h + c.arm_length_m + c.section_length_m)
    for i in range(c.section_lanes):
        y = (i + 0.5) * c.lane_width_m
        # Eastbound drives on the south side (y < 0), westbound on the north side.
        lanes[f"X_in_{i}"] = _straight(f"X_in_{i}", (x1, -y), (x0, -y), c, c.section_speed_limit_mps)
        lanes[f"X_out_{i}"] = _straight(f"X_out_{i}", (x0, y), (x1, y), c, c.section_speed_limit_mps)
    layout = DemoLayout(graph=LaneGraph(lanes=lanes), config=c)
    _connect_section(lanes, c)
    _add_junction_lanes(layout)
    _set_neighbours(lanes, c)
    layout.graph.junctions["J"] = Junction("J", np.array([[-h, -h], [h, -h], [h, h], [-h, h]], dtype=float))
    _add_crosswalks(layout)
    return layout


def _arm_point(arm: str, dist: float, direction: str, i: int, c: DemoMapConfig) -> tuple[float, float]:
    """A point on lane i of an arm at `dist` from the centre. Inbound lanes lie to the right of a
    vehicle driving in, i.e. on the left of the outward arm direction."""
    ux, uy = _ARM_DIR[arm]
    left_x, left_y = -uy, ux  # left of the outward direction
    side = 1.0 if direction == "in" else -1.0
    off = side * (i + 0.5) * c.lane_width_m
    return (ux * dist + left_x * off, uy * dist + left_y * off)


def _straight(lane_id: str, a: tuple[float, float], b: tuple[float, float], c: DemoMapConfig, limit: float) -> Lane:
    a_, b_ = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = max(2, int(round(np.linalg.norm(b_ - a_) / c.sample_spacing_m)) + 1)
    line = a_ + np.linspace(0.0, 1.0, n)[:, None] * (b_ - a_)
    return _lane_from_centerline(lane_id, line, c, limit)


def _lane_from_centerline(lane_id: str, line: np.ndarray, c: DemoMapConfig, limit: float) -> Lane:
    tangent = np.gradient(line, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal_left = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    half = 0.5 * c.lane_width_m
    return Lane(
        id=lane_id,
        centerline=line,
        width_m=c.lane_width_m,
        left_boundary=line + half * normal_left,
        right_boundary=line - half * normal_left,
        speed_limit_mps=limit,
    )


def _link(lanes: dict[str, Lane], a: str, b: str) -> None:
    lanes[a].successors.append(b)
    lanes[b].predecessors.append(a)


def _connect_section(lanes: dict[str, Lane], c: DemoMapConfig) -> None:
    # The section's outermost lanes have no counterpart on the two-lane arm: X_in_2 ends (a lane drop)
    # and X_out_2 begins, which is where the merging and lane-changing traffic of the demo comes from.
    for i in range(2):
        _link(lanes, f"X_in_{i}", f"W_in_{i}")
        _link(lanes, f"W_out_{i}", f"X_out_{i}")


def _add_junction_lanes(layout: DemoLayout) -> None:
    c, lanes = layout.config, layout.graph.lanes
    for arm in ARMS:
        moves = [
            ("straight", 0, OPPOSITE[arm], 0),
            ("straight", 1, OPPOSITE[arm], 1),
            ("left", 0, LEFT_OF[arm], 0),
            ("right", 1, RIGHT_OF[arm], 1),
        ]
        for turn, i, to_arm, j in moves:
            src, dst = lanes[f"{arm}_in_{i}"], lanes[f"{to_arm}_out_{j}"]
            lane_id = f"J_{arm}{i}_{to_arm}{j}"
            line = _connector(src.centerline, dst.centerline, turn)
            lane = _lane_from_centerline(lane_id, line, c, c.urban_speed_limit_mps)
            lane.junction_id = "J"
            lanes[lane_id] = lane
            _link(lanes, src.id, lane_id)
            _link(lanes, lane_id, dst.id)
            layout.connectors.setdefault((arm, turn), []).append(lane_id)


def _connector(src: np.ndarray, dst: np.ndarray, turn: str, n: int = 61) -> np.ndarray:
    """Cubic Bezier from the end of `src` to the start of `dst`, tangent to both.

    Dense enough (61 points) that the end segments are within 1 degree of the tangents, so the heading
    along a route through the junction has no visible kink.
    """
    p0, p3 = src[-1], dst[0]
    h0 = (src[-1] - src[-2]) / np.linalg.norm(src[-1] - src[-2])
    h3 = (dst[1] - dst[0]) / np.linalg.norm(dst[1] - dst[0])
    chord = float(np.linalg.norm(p3 - p0))
    # 0.5523 r approximates a circular quarter arc; a straight move uses thirds for uniform spacing.
    k = chord / 3.0 if turn == "straight" else 0.5523 * chord / np.sqrt(2.0)
    p1, p2 = p0 + k * h0, p3 - k * h3
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3


def _set_neighbours(lanes: dict[str, Lane], c: DemoMapConfig) -> None:
    def pair(left: str, right: str, same: bool) -> None:
        # `left` is to the left of `right`, seen in `right`'s driving direction.
        lanes[right].left_neighbor, lanes[right].left_same_direction = left, same
        if same:
            lanes[left].right_neighbor, lanes[left].right_same_direction = right, True
        else:
            # Opposing lanes touch with their left sides.
            lanes[left].left_neighbor, lanes[left].left_same_direction = right, False

    for road, n in [(a, 2) for a in ARMS] + [("X", c.section_lanes)]:
        pair(f"{road}_out_0", f"{road}_in_0", same=False)
        for i in range(n - 1):
            pair(f"{road}_in_{i}", f"{road}_in_{i + 1}", same=True)
            pair(f"{road}_out_{i}", f"{road}_out_{i + 1}", same=True)
    for arm in ARMS:
        # The two straight junction lanes of an approach run side by side through the junction.
        pair(f"J_{arm}0_{OPPOSITE[arm]}0", f"J_{arm}1_{OPPOSITE[arm]}1", same=True)


def _add_crosswalks(layout: DemoLayout) -> None:
    c = layout.config
    half_road = 2 * c.lane_width_m + c.sidewalk_m
    d0 = c.junction_half_size_m + c.crosswalk_gap_m
    d1 = d0 + c.crosswalk_width_m
    for arm in ARMS:
        u = np.asarray(_ARM_DIR[arm])
        left = np.array([-u[1], u[0]])
        corners = [
            d0 * u - half_road * left,
            d1 * u - half_road * left,
            d1 * u + half_road * left,
            d0 * u + half_road * left,
        ]
        cid = f"C_{arm}"
        layout.graph.crosswalks[cid] = Crosswalk(cid, np.array(corners, dtype=float))
        mid = 0.5 * (d0 + d1) * u
        layout.crossing_ends[cid] = (mid - half_road * left, mid + half_road * left)
