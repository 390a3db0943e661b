import json

from tests.api.conftest import auth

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
    assert r1.status_code == 201, r1.text
    assert r1.json()["source_format"] == "fleetcast-json" and r1.json()["summary"]["lanes"] == 2
    same = app_client.put("/v1/areas/alpha/map", headers=h, content=json.dumps(SIMPLE_MAP))
    assert same.status_code == 200 and same.json()["version"] == r1.json()["version"]
    wider = json.loads(json.dumps(SIMPLE_MAP))
    wider["lanes"][0]["width_m"] = 4.0
    r2 = app_client.put("/v1/areas/alpha/map", headers=h, content=json.dumps(wider))
    assert r2.status_code == 201 and r2.json()["version"] == r1.json()["version"] + 1
    versions = [m["version"] for m in app_client.get("/v1/areas/alpha/maps", headers=h).json()]
    assert versions[-2:] == [r1.json()["version"], r2.json()["version"]]
    graph = app_client.get(f"/v1/areas/alpha/maps/{r1.json()['version']}/lane-graph", headers=h).json()
    assert [lane["id"] for lane in graph["lanes"]] == ["a", "b"] and graph["lanes"][0]["width_m"] == 3.5
    graph2 = app_client.get(f"/v1/areas/alpha/maps/{r2.json()['version']}/lane-graph", headers=h).json()
    assert graph2["lanes"][0]["width_m"] == 4.0


def test_bad_map_names_the_offending_element_and_adds_no_version(app_client, keys, areas):
    h = auth(keys["uploader"])
    before = app_client.get("/v1/areas/alpha/maps", headers=h).json()
    bad = json.loads(json.dumps(SIMPLE_MAP))
    bad["lanes"][0]["successors"] = ["zzz"]
    r = app_client.put("/v1/areas/alpha/map", headers=h, content=json.dumps(bad))
    assert r.status_code == 422
    assert "zzz" in r.json()["message"] and r.json()["where"].get("lane") == "a"
    r = app_client.put("/v1/areas/alpha/map", headers=h, content=b"not a map at all")
    assert r.status_code == 422 and "not recognised" in r.json()["message"]
    # Numbers no map holds: 400 digits, an overflowing exponent, NaN. 422, never a server error.
    for literal in ("9" * 400, "1e400", "NaN", "-Infinity"):
        text = json.dumps(SIMPLE_MAP).replace("3.5", literal, 1)
        r = app_client.put("/v1/areas/alpha/map", headers=h, content=text)
        assert r.status_code == 422 and r.json()["where"].get("lane") == "a", (literal[:10], r.text[:200])
        assert "width_m" in r.json()["message"]
    assert app_client.get("/v1/areas/alpha/maps", headers=h).json() == before


def test_commonroad_map_upload(app_client, keys, areas, ngsim_dir):
    data = (ngsim_dir / "USA_Lanker-2_10_T-1.xml.gz").read_bytes()
    r = app_client.put("/v1/areas/alpha/map?format=commonroad", headers=auth(keys["admin"]), content=data)
    assert r.status_code == 201, r.text
    assert r.json()["source_format"] == "commonroad" and r.json()["summary"]["lanes"] > 10
