import json

from tests.api.conftest import auth, upload_map, wait_map
from tests.core.maps.osm_fixture import build_osm
from tests.core.maps.test_lanelet2_tolerant import OFFSET, SPLIT_NODES, SPLIT_RELATIONS, SPLIT_WAYS, UTM, utm_osm

SIMPLE_MAP = {
    "format_version": 1,
    "lanes": [
        {"id": "a", "centerline": [[0, 0], [50, 0]], "width_m": 3.5, "successors": ["b"]},
        {"id": "b", "centerline": [[50, 0], [100, 0]], "width_m": 3.5, "predecessors": ["a"]},
    ],
}


def test_upload_list_and_get_map_versions(app_client, keys, areas):
    h = auth(keys["uploader"])
    r1 = app_client.put("/v1/areas/alpha/map", headers=h, content=json.dumps(SIMPLE_MAP))
    assert r1.status_code == 202, r1.text
    assert r1.json()["status"] in ("received", "validating", "valid")
    v1 = wait_map(app_client, keys["uploader"], "alpha", r1.json()["version"])
    assert v1["status"] == "valid" and v1["reason"] is None
    assert v1["source_format"] == "fleetcast-json" and v1["summary"]["lanes"] == 2
    same = app_client.put("/v1/areas/alpha/map", headers=h, content=json.dumps(SIMPLE_MAP))
    assert same.status_code == 200 and same.json()["version"] == v1["version"] and same.json()["status"] == "valid"
    wider = json.loads(json.dumps(SIMPLE_MAP))
    wider["lanes"][0]["width_m"] = 4.0
    v2 = upload_map(app_client, keys["uploader"], "alpha", json.dumps(wider))
    assert v2["status"] == "valid" and v2["version"] == v1["version"] + 1
    versions = [m["version"] for m in app_client.get("/v1/areas/alpha/maps", headers=h).json()]
    assert versions[-2:] == [v1["version"], v2["version"]]
    graph = app_client.get(f"/v1/areas/alpha/maps/{v1['version']}/lane-graph", headers=h).json()
    assert [lane["id"] for lane in graph["lanes"]] == ["a", "b"] and graph["lanes"][0]["width_m"] == 3.5
    graph2 = app_client.get(f"/v1/areas/alpha/maps/{v2['version']}/lane-graph", headers=h).json()
    assert graph2["lanes"][0]["width_m"] == 4.0


def _valid_versions(client, h) -> list[int]:
    return [m["version"] for m in client.get("/v1/areas/alpha/maps", headers=h).json() if m["status"] == "valid"]


def test_bad_map_is_rejected_naming_the_element_and_leaves_the_valid_map(app_client, keys, areas):
    h = auth(keys["uploader"])
    upload_map(app_client, keys["uploader"], "alpha", json.dumps(SIMPLE_MAP))
    before = _valid_versions(app_client, h)
    bad = json.loads(json.dumps(SIMPLE_MAP))
    bad["lanes"][0]["successors"] = ["zzz"]
    row = upload_map(app_client, keys["uploader"], "alpha", json.dumps(bad))
    assert row["status"] == "rejected" and "zzz" in row["reason"] and "lane=a" in row["reason"], row
    assert row["summary"] == {}
    r = app_client.get(f"/v1/areas/alpha/maps/{row['version']}/lane-graph", headers=h)
    assert r.status_code == 409 and r.json()["error"] == "map_not_valid"
    row = upload_map(app_client, keys["uploader"], "alpha", b"not a map at all")
    assert row["status"] == "rejected" and "not recognised" in row["reason"]
    # Numbers no map holds: 400 digits, an overflowing exponent, NaN. Rejected naming the field, never a crash.
    for literal in ("9" * 400, "1e400", "NaN", "-Infinity"):
        text = json.dumps(SIMPLE_MAP).replace("3.5", literal, 1)
        row = upload_map(app_client, keys["uploader"], "alpha", text)
        assert row["status"] == "rejected" and "lane=a" in row["reason"] and "width_m" in row["reason"], row
    assert _valid_versions(app_client, h) == before


def test_a_rejected_map_is_validated_again_when_uploaded_again_with_its_format(app_client, keys, areas):
    # Lanelet2 XML sent as fleetcast-json is rejected; the same bytes under the right format are valid.
    osm = build_osm()
    wrong = upload_map(app_client, keys["uploader"], "alpha", osm, fmt="fleetcast-json")
    assert wrong["status"] == "rejected"
    right = upload_map(app_client, keys["uploader"], "alpha", osm, fmt="lanelet2")
    assert right["version"] == wrong["version"] and right["status"] == "valid", right
    assert right["source_format"] == "lanelet2" and right["summary"]["lanes"] > 1


def test_commonroad_map_upload(app_client, keys, areas, ngsim_dir):
    data = (ngsim_dir / "USA_Lanker-2_10_T-1.xml.gz").read_bytes()
    row = upload_map(app_client, keys["admin"], "alpha", data, fmt="commonroad")
    assert row["status"] == "valid", row
    assert row["source_format"] == "commonroad" and row["summary"]["lanes"] > 10


def test_lanelet2_tolerant_by_default_strict_on_request_with_the_import_report(app_client, keys, areas):
    h = auth(keys["admin"])
    data = build_osm(nodes=SPLIT_NODES, ways=SPLIT_WAYS, relations=SPLIT_RELATIONS)
    strict = upload_map(app_client, keys["admin"], "beta", data, query="strict=true")
    assert strict["status"] == "rejected" and "exactly one left bound way" in strict["reason"], strict
    assert strict["import_options"]["strict"] is True
    # The same bytes without strict are a new version (other options), and valid with what was done listed.
    tolerant = upload_map(app_client, keys["admin"], "beta", data)
    assert tolerant["version"] == strict["version"] + 1 and tolerant["status"] == "valid", tolerant
    report = tolerant["summary"]["import_report"]
    assert report["counts"] == {"repaired": 2, "skipped": 1}
    assert [(e["id"], e["repair"]) for e in report["repaired"]][0] == ("A", "left bound joined from ways B1, B2")
    assert report["skipped"][0]["id"] == "Z" and "do not chain" in report["skipped"][0]["reason"]
    lanes = app_client.get(f"/v1/areas/beta/maps/{tolerant['version']}/lane-graph", headers=h).json()["lanes"]
    assert sorted(lane["id"] for lane in lanes) == ["A", "C", "D", "R", "W"]


def test_lanelet2_projection_given_with_the_upload(app_client, keys, areas):
    h = auth(keys["admin"])
    query = f"projection={UTM}&offset_x={OFFSET[0]}&offset_y={OFFSET[1]}"
    row = upload_map(app_client, keys["admin"], "beta", utm_osm(), fmt="lanelet2", query=query)
    assert row["status"] == "valid", row
    assert row["import_options"] == {"strict": False, "projection": UTM, "offset_x": OFFSET[0], "offset_y": OFFSET[1]}
    lane = app_client.get(f"/v1/areas/beta/maps/{row['version']}/lane-graph", headers=h).json()["lanes"][0]
    assert [[round(v, 6) for v in p] for p in lane["centerline"]] == [[0, 1.75], [50, 1.75]]
    bad = upload_map(app_client, keys["admin"], "beta", utm_osm(), fmt="lanelet2", query="projection=EPSG:4326")
    assert bad["status"] == "rejected" and "not a projected" in bad["reason"]
    # Bounded before any work: an overlong projection or a non-finite offset is a 422, and no version.
    before = len(app_client.get("/v1/areas/beta/maps", headers=h).json())
    for q in ("projection=" + "x" * 1001, "offset_x=nan", "offset_y=1e9"):
        r = app_client.put(f"/v1/areas/beta/map?{q}", headers=h, content=utm_osm())
        assert r.status_code == 422, (q, r.text)
    assert len(app_client.get("/v1/areas/beta/maps", headers=h).json()) == before
