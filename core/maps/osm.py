"""OSM primitives that the Lanelet2 reader and its regulatory elements share."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np


def osm_tags(element: ET.Element) -> dict[str, str]:
    """An element's <tag k=… v=…/> pairs."""
    return {t.get("k", ""): t.get("v", "") for t in element.findall("tag")}


def node_coords(nodes: list[str], xy: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 2) map-frame points of node ids."""
    return np.asarray([xy[n] for n in nodes], dtype=np.float64)
