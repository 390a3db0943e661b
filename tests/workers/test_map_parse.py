"""The map parser's child process: what it returns for a valid map, and the memory and time caps that
bound a hostile one (workers/map_parse.py)."""

from __future__ import annotations

import gzip
import json

from core.maps.io import load_map
from core.maps.json_format import dump_lane_graph_json
from tests.api.test_maps import SIMPLE_MAP
from workers.map_parse import MapRejection, ParsedMap, parse_map_file

MiB = 1 << 20


def test_a_valid_map_comes_back_normalised_as_an_in_process_parse_would(tmp_path):
    source = tmp_path / "map.json"
    source.write_text(json.dumps(SIMPLE_MAP))
    got = parse_map_file(source, tmp_path / "out.json", None, 3072, 60)
    assert isinstance(got, ParsedMap), got
    assert got.source_format == "fleetcast-json" and got.summary["lanes"] == 2
    assert got.lane_graph_json == dump_lane_graph_json(load_map(source.read_bytes()))


def test_a_map_that_needs_more_memory_than_the_cap_is_rejected_saying_so(tmp_path):
    # 200 MiB of whitespace in 200 KB of gzip: under the decompression limit, over a 512 MiB address space.
    source = tmp_path / "wide.xml.gz"
    source.write_bytes(gzip.compress(b"<commonRoad>" + b" " * (200 * MiB) + b"</commonRoad>", 6))
    got = parse_map_file(source, tmp_path / "out.json", "commonroad", 512, 60)
    assert got == MapRejection("map needs more than the parser's memory limit of 512 MiB")
    # With room to spare it parses, and is rejected on its merits.
    got = parse_map_file(source, tmp_path / "out.json", "commonroad", 3072, 60)
    assert got == MapRejection("map has no lanes")


def test_a_map_that_parses_past_the_time_limit_is_stopped(tmp_path):
    source = tmp_path / "wide.xml.gz"
    source.write_bytes(gzip.compress(b"<commonRoad>" + b" " * (200 * MiB) + b"</commonRoad>", 6))
    got = parse_map_file(source, tmp_path / "out.json", "commonroad", 3072, 0.2)
    assert got == MapRejection("map parsing took longer than the limit of 0.2 s")
