"""A small Lanelet2 OSM map, generated as text by the tests (no binary fixtures).

The road (local metres, x east, y north):

    y=7    c0 -------- c1                     W: west-bound, left bound B (shared with A), right Cw
    y=3.5  b0 --- B -- b1 ------- b2          A: east-bound x 0..50, left B, right Aw
    y=0    a0 --- Aw - a1 ------- a2          C: east-bound x 50..100, continues A
    y=-3.5 r0 -------- r1                     R: east-bound right of A (left bound Aw)
                        \\ D turns left from the end of A, north-east
"""

from __future__ import annotations

import pyproj

NODES = {
    "a0": (0.0, 0.0),
    "a1": (50.0, 0.0),
    "a2": (100.0, 0.0),
    "b0": (0.0, 3.5),
    "b1": (50.0, 3.5),
    "b2": (100.0, 3.5),
    "c0": (0.0, 7.0),
    "c1": (50.0, 7.0),
    "r0": (0.0, -3.5),
    "r1": (50.0, -3.5),
    "dl": (60.0, 20.0),
    "dr": (63.5, 20.0),
    "m1": (50.0, 1.75),
    "m2": (100.0, 1.75),
    "k0": (40.0, -3.5),
    "k1": (44.0, -3.5),
    "k2": (44.0, 7.0),
    "k3": (40.0, 7.0),
}
WAYS = {
    "B": ["b0", "b1"],
    "Aw": ["a0", "a1"],
    "Cw": ["c0", "c1"],  # drawn east although W drives west along it
    "Rw": ["r0", "r1"],
    "Cl": ["b1", "b2"],
    "Cr": ["a1", "a2"],
    "Cc": ["m2", "m1"],  # C's centerline, drawn against the driving direction
    "Dl": ["b1", "dl"],
    "Dr": ["a1", "dr"],
    "K1": ["k0", "k1", "k2"],
    "K2": ["k0", "k3", "k2"],  # the second half of the crosswalk ring runs the other way
}


def lanelet_relation(left: str, right: str, **tags: str) -> tuple[dict, list]:
    return {"type": "lanelet", "subtype": "road", **tags}, [("way", left, "left"), ("way", right, "right")]


RELATIONS: dict[str, tuple[dict, list]] = {
    "A": lanelet_relation("B", "Aw", speed_limit="50"),
    "W": lanelet_relation("B", "Cw"),
    "R": lanelet_relation("Aw", "Rw", speed_limit="30 mph"),
    "C": ({"type": "lanelet"}, [("way", "Cl", "left"), ("way", "Cr", "right"), ("way", "Cc", "centerline")]),
    "D": lanelet_relation("Dl", "Dr"),
    "X": ({"type": "multipolygon", "subtype": "crosswalk"}, [("way", "K1", "outer"), ("way", "K2", "outer")]),
    "T": ({"type": "regulatory_element", "subtype": "traffic_light"}, [("relation", "A", "refers")]),
}

ORIGIN = (49.0069, 8.4037)  # Karlsruhe


def _tags(tags: dict) -> str:
    return "".join(f'<tag k="{k}" v="{v}"/>' for k, v in tags.items())


def build_osm(
    nodes: dict = NODES,
    ways: dict = WAYS,
    relations: dict = RELATIONS,
    lat_lon_origin: tuple[float, float] | None = None,
    header: str = "",
) -> bytes:
    """OSM XML with local_x/local_y node tags, or (given an origin) lat/lon projected from them."""
    parts = [f'<?xml version="1.0"?><osm version="0.6" generator="test">{header}']
    if lat_lon_origin is not None:
        to_wgs84 = pyproj.Transformer.from_crs(tmerc(lat_lon_origin), "EPSG:4326", always_xy=True)
    for node_id, (x, y) in nodes.items():
        if lat_lon_origin is None:
            parts.append(f'<node id="{node_id}" lat="0" lon="0">{_tags({"local_x": x, "local_y": y})}</node>')
        else:
            lon, lat = to_wgs84.transform(x, y)
            parts.append(f'<node id="{node_id}" lat="{lat!r}" lon="{lon!r}"/>')
    for way_id, refs in ways.items():
        parts.append(f'<way id="{way_id}">' + "".join(f'<nd ref="{r}"/>' for r in refs) + "</way>")
    for rel_id, (tags, members) in relations.items():
        body = "".join(f'<member type="{t}" ref="{r}" role="{role}"/>' for t, r, role in members)
        parts.append(f'<relation id="{rel_id}">{body}{_tags(tags)}</relation>')
    parts.append("</osm>")
    return "".join(parts).encode()


def tmerc(origin: tuple[float, float]) -> pyproj.CRS:
    return pyproj.CRS.from_proj4(f"+proj=tmerc +lat_0={origin[0]} +lon_0={origin[1]} +k=1 +ellps=WGS84")
