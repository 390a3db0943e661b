"""import_commonroad on small generated scenarios: alignment, conversion, layout, and bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from core.errors import ConfigError, ImportDataError
from core.importers.commonroad_scenarios import import_commonroad
from core.logs.contract import ObstacleType
from core.logs.reader import read_log
from core.maps.json_format import parse_lane_graph_json
from tests.core.importers.cr_samples import Obs, straight_obstacle, write_scenario

SHIFT = (5.25, -3.5)  # how much scenario _2 is translated against _1


def _two_scenarios(tmp: Path) -> list[Path]:
    car = straight_obstacle("7", 5.0, 0.0, 10.0, range(0, 30))
    ped = Obs(
        "8",
        type="pedestrian",
        length=0.5,
        width=0.6,
        states=[(3 + k, 20.0, -5.0 + 0.13 * k, math.pi / 2, 1.3) for k in range(20)],
    )
    bike = Obs("9", type="bicycle", states=[(0, 1.0, 1.0, 0.3, 4.0), (1, 1.38, 1.12, 0.3, 4.0)])
    truck = Obs("10", type="truck", length=9.0, width=2.5, states=[(5, 60.0, 0.0, 0.0, 0.0)])
    odd = Obs("11", type="constructionZone", states=[(0, 70.0, 3.0, 0.0, 0.0)])
    # The same vehicle as "7" under another id, in a file that starts 1.2 s (12 steps) later.
    late = straight_obstacle("70", 5.0 + 12 * 1.0, 0.0, 10.0, range(0, 18))
    return [
        write_scenario(tmp, "ZAM_Test-1_1_T-1", [car, ped, bike, truck, odd]),
        write_scenario(tmp, "ZAM_Test-1_2_T-1", [late], offset=SHIFT),
    ]


@pytest.fixture
def imported(tmp_path: Path):
    files = _two_scenarios(tmp_path / "in")
    return import_commonroad(list(reversed(files)), tmp_path / "out"), tmp_path / "out"


@pytest.fixture(autouse=True)
def _input_dir(tmp_path: Path):
    (tmp_path / "in").mkdir()


def test_one_area_with_the_first_scenario_as_reference(imported):
    areas, out = imported
    assert [a.map_id for a in areas] == ["ZAM_Test-1"]
    area = areas[0]
    assert area.reference == "ZAM_Test-1_1_T-1"
    assert [s.benchmark_id for s in area.scenarios] == ["ZAM_Test-1_1_T-1", "ZAM_Test-1_2_T-1"]
    assert area.scenarios[0].offset_m == (0.0, 0.0)
    np.testing.assert_allclose(area.scenarios[1].offset_m, (-SHIFT[0], -SHIFT[1]), atol=1e-9)
    assert area.scenarios[1].residual_std_m < 1e-6
    assert sorted(p.name for p in (out / "ZAM_Test-1").iterdir()) == [
        "alignment.json",
        "logs",
        "map.json",
        "overlap_groups.json",
    ]
    graph = parse_lane_graph_json(area.map_path.read_bytes())
    assert sorted(graph.lanes) == ["10", "11"]
    np.testing.assert_allclose(graph.lanes["10"].centerline[0], (0.0, 0.0), atol=1e-9)


def test_obstacles_become_tracks_in_the_area_frame(imported):
    areas, _ = imported
    first, second = (read_log(s.log_path) for s in areas[0].scenarios)
    assert first.metadata.road_test_id == "ZAM_Test-1_1_T-1"
    assert first.metadata.vehicle_id == "ngsim" and first.metadata.area == "ZAM_Test-1"
    assert first.ego_poses == [] and first.plans == []
    assert [f.timestamp_ns for f in first.frames] == [k * 100_000_000 for k in range(30)]
    types = {o.track_id: o.type for f in first.frames for o in f.obstacles}
    assert types == {
        "7": ObstacleType.VEHICLE,
        "8": ObstacleType.PEDESTRIAN,
        "9": ObstacleType.BICYCLE,
        "10": ObstacleType.VEHICLE,
        "11": ObstacleType.UNKNOWN,
    }
    ped = [o for f in first.frames for o in f.obstacles if o.track_id == "8"]
    assert len(ped) == 20
    assert [k for k, f in enumerate(first.frames) if any(o.track_id == "8" for o in f.obstacles)] == list(range(3, 23))
    p = ped[0]
    assert (p.x, p.y, p.length, p.width) == pytest.approx((20.0, -5.0, 0.5, 0.6))
    assert (p.vx, p.vy) == pytest.approx((0.0, 1.3), abs=1e-12)
    bike = next(o for o in first.frames[0].obstacles if o.track_id == "9")
    assert (bike.vx, bike.vy) == pytest.approx((4.0 * math.cos(0.3), 4.0 * math.sin(0.3)))
    # Scenario _2 was written shifted by SHIFT; in the log its car is back in the reference frame.
    late = [o for f in second.frames for o in f.obstacles]
    assert (late[0].x, late[0].y) == pytest.approx((17.0, 0.0), abs=1e-9)


def test_overlap_groups_link_scenarios_that_share_a_vehicle(imported):
    areas, _ = imported
    area = areas[0]
    assert area.overlap_groups == [["ZAM_Test-1_1_T-1", "ZAM_Test-1_2_T-1"]]
    doc = json.loads(area.overlap_groups_path.read_text())
    assert doc["groups"] == area.overlap_groups
    (pair,) = doc["shared_pairs"]
    assert pair["n_shared_vehicles"] == 1 and pair["b_starts_after_a_s"] == [1.2]
    # Ids differ ("7" and "70"), so the id-based grouping keeps them apart.
    assert area.track_id_groups == [["ZAM_Test-1_1_T-1"], ["ZAM_Test-1_2_T-1"]]


def test_protobuf_logs_hold_the_same_content(tmp_path: Path):
    files = _two_scenarios(tmp_path / "in")
    (a,) = import_commonroad(files, tmp_path / "json")
    (b,) = import_commonroad(files, tmp_path / "pb", encoding="protobuf")
    for sa, sb in zip(a.scenarios, b.scenarios, strict=True):
        assert read_log(sa.log_path) == read_log(sb.log_path)


def test_reimport_replaces_the_area(tmp_path: Path):
    files = _two_scenarios(tmp_path / "in")
    import_commonroad(files, tmp_path / "out")
    (area,) = import_commonroad(files[1:], tmp_path / "out")
    assert area.reference == "ZAM_Test-1_2_T-1" and area.scenarios[0].offset_m == (0.0, 0.0)
    assert [p.name for p in (tmp_path / "out" / "ZAM_Test-1" / "logs").iterdir()] == ["ZAM_Test-1_2_T-1.mcap"]
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["ZAM_Test-1"]  # no staging left behind


def _assert_untouched(out: Path) -> None:
    assert not out.exists() or list(out.iterdir()) == []


def test_geometry_that_is_not_a_translation_is_rejected_naming_the_file(tmp_path: Path):
    car = [straight_obstacle("1", 0.0, 0.0, 5.0, range(5))]
    good = write_scenario(tmp_path / "in", "ZAM_Test-1_1_T-1", car)
    bent = write_scenario(tmp_path / "in", "ZAM_Test-1_2_T-1", car, offset=(3.0, 1.0), bend_m=0.5)
    with pytest.raises(ImportDataError) as err:
        import_commonroad([good, bent], tmp_path / "out")
    assert err.value.where["file"] == str(bent)
    assert "translation" in err.value.message
    _assert_untouched(tmp_path / "out")


def test_lanelet_ids_must_match_the_reference(tmp_path: Path):
    car = [straight_obstacle("1", 0.0, 0.0, 5.0, range(5))]
    good = write_scenario(tmp_path / "in", "ZAM_Test-1_1_T-1", car)
    other = write_scenario(tmp_path / "in", "ZAM_Test-1_2_T-1", car, lanelet_ids=("10", "12"))
    with pytest.raises(ImportDataError) as err:
        import_commonroad([good, other], tmp_path / "out")
    assert err.value.where["file"] == str(other) and err.value.where["missing"] == "11"
    _assert_untouched(tmp_path / "out")


def test_one_bad_area_stops_the_import_before_anything_is_written(tmp_path: Path):
    car = [straight_obstacle("1", 0.0, 0.0, 5.0, range(5))]
    fine = write_scenario(tmp_path / "in", "AAA_Good-1_1_T-1", car)
    empty = write_scenario(tmp_path / "in", "ZZZ_Empty-1_1_T-1", [])
    with pytest.raises(ImportDataError, match="no dynamic obstacles"):
        import_commonroad([fine, empty], tmp_path / "out")
    _assert_untouched(tmp_path / "out")


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda x: x.replace(b'benchmarkID="ZAM_Test-1_1_T-1"', b'benchmarkID="../x_1_T-1"'), "benchmarkID"),
        (lambda x: x.replace(b'benchmarkID="ZAM_Test-1_1_T-1"', b'benchmarkID="ZAMTest"'), "benchmark id"),
        (lambda x: x.replace(b"<exact>2</exact></time>", b"<exact>1.5</exact></time>"), "integer step"),
        (lambda x: x.replace(b"<velocity><exact>5.0", b"<velocity><exact>fast"), "not a number"),
        (lambda x: x.replace(b"<rectangle><length>4.5</length><width>1.8</width></rectangle>", b"<polygon/>"), "shape"),
        (lambda x: x[: len(x) // 2], "XML"),
    ],
)
def test_malformed_scenarios_are_import_errors(tmp_path: Path, mutate, message):
    path = write_scenario(
        tmp_path / "in", "ZAM_Test-1_1_T-1", [straight_obstacle("1", 0.0, 0.0, 5.0, range(5))], gz=False
    )
    path.write_bytes(mutate(path.read_bytes()))
    with pytest.raises(ImportDataError, match=message) as err:
        import_commonroad([path], tmp_path / "out")
    assert err.value.where["file"] == str(path)
    _assert_untouched(tmp_path / "out")


def test_two_files_with_one_benchmark_id_are_rejected(tmp_path: Path):
    car = [straight_obstacle("1", 0.0, 0.0, 5.0, range(5))]
    a = write_scenario(tmp_path / "in", "ZAM_Test-1_1_T-1", car)
    b = write_scenario(tmp_path / "in", "ZAM_Test-1_1_T-1", car, gz=False)
    with pytest.raises(ImportDataError, match="same benchmark id"):
        import_commonroad([a, b], tmp_path / "out")
    # The same file listed twice is one scenario.
    (area,) = import_commonroad([a, a], tmp_path / "out")
    assert len(area.scenarios) == 1


def test_unknown_encoding_is_a_config_error(tmp_path: Path):
    with pytest.raises(ConfigError):
        import_commonroad([], tmp_path / "out", encoding="yaml")
    assert import_commonroad([], tmp_path / "out") == []


def test_sections_of_several_map_ids_tile_into_one_area_each_vehicle_on_its_own_lanes(tmp_path: Path):
    """Disjoint road sections in their own frames (NGSIM US-101) become one area: the map lays them side
    by side, lane ids prefixed by the map id, and every log is shifted with its section."""
    from core.importers.commonroad_scenarios import TILE_GAP_M
    from core.maps.index import MapIndex

    a = write_scenario(tmp_path / "in", "ZAM_Road-1_1_T-1", [straight_obstacle("1", 5.0, 0.0, 10.0, range(20))])
    b = write_scenario(tmp_path / "in", "ZAM_Road-2_1_T-1", [straight_obstacle("1", 5.0, 0.0, 10.0, range(20))])
    areas = import_commonroad([b, a], tmp_path / "out", tiled_area="road")
    assert [x.map_id for x in areas] == ["road"] and sorted(p.name for p in (tmp_path / "out").iterdir()) == ["road"]
    area = areas[0]
    graph = parse_lane_graph_json(area.map_path.read_bytes())
    assert sorted(graph.lanes) == ["ZAM_Road-1/10", "ZAM_Road-1/11", "ZAM_Road-2/10", "ZAM_Road-2/11"]
    for lane_id, lane in graph.lanes.items():  # relations stay within the section
        related = lane.successors + lane.predecessors + [lane.left_neighbor, lane.right_neighbor]
        assert all(r.split("/")[0] == lane_id.split("/")[0] for r in related if r is not None)
    assert any(lane.left_neighbor or lane.right_neighbor or lane.successors for lane in graph.lanes.values())
    first_end = max(graph.lanes[k].centerline[:, 0].max() for k in graph.lanes if k.startswith("ZAM_Road-1/"))
    second_start = min(graph.lanes[k].centerline[:, 0].min() for k in graph.lanes if k.startswith("ZAM_Road-2/"))
    assert second_start - first_end == pytest.approx(TILE_GAP_M)
    index = MapIndex(graph)
    for scenario in area.scenarios:
        section = scenario.benchmark_id.rsplit("_", 2)[0]
        track = read_log(scenario.log_path).frames[5].obstacles[0]
        # The vehicle sits on its own section's lane, as it did in its own frame.
        nearest = index.nearest_lanes(track.x, track.y, max_distance_m=2.0)
        assert nearest and nearest[0].lane_id.startswith(section + "/")
    assert read_log(area.scenarios[0].log_path).metadata.area == "road"
    with pytest.raises(ConfigError, match="tiled area name"):
        import_commonroad([a], tmp_path / "out2", tiled_area="../x")
