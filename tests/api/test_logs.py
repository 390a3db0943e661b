import pytest

from tests.api.conftest import auth, wait_log
from tests.support import obstacle_dict, raw_json_log, straight_line_log


@pytest.fixture(scope="module")
def valid_log(app_client, keys, areas, tmp_path_factory):
    path = straight_line_log(tmp_path_factory.mktemp("logs") / "good.mcap", road_test_id="rt-good")
    r = app_client.post("/v1/areas/alpha/logs?filename=good.mcap", headers=auth(keys["uploader"]),
                        content=path.read_bytes())
    assert r.status_code == 201, r.text
    row = wait_log(app_client, keys["uploader"], "alpha", r.json()["id"])
    assert row["status"] == "valid", row
    return row, path


def _upload(client, key, data, area="alpha"):
    return client.post(f"/v1/areas/{area}/logs", headers=auth(key), content=data)


def test_valid_log_gets_stats(valid_log):
    row, path = valid_log
    assert row["stats"]["frames"] == 120
    assert row["stats"]["obstacles_by_type"]["vehicle"] == 4
    assert row["stats"]["samples_by_type"]["vehicle"] == 4 * 120  # four vehicles in every frame
    assert row["road_test_id"] == "rt-good"
    import hashlib

    assert row["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()


def test_duplicate_upload_returns_the_existing_log(app_client, keys, valid_log):
    row, path = valid_log
    r = _upload(app_client, keys["uploader"], path.read_bytes())
    assert r.status_code == 200 and r.json()["id"] == row["id"]
    ids = [x["id"] for x in app_client.get("/v1/areas/alpha/logs", headers=auth(keys["uploader"])).json()]
    assert ids.count(row["id"]) == 1


def _nan_log(path):
    frames = [{"timestamp_ns": 10**9 + k * 10**8, "obstacles": [obstacle_dict("a", 0.3 * k)]} for k in range(20)]
    frames[5]["obstacles"][0]["x"] = float("nan")  # json.dumps writes NaN, which JSON parsers may accept
    return raw_json_log(path, frames)


def _garbage_schema_log(path):
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("fleetcast.log.PerceptionFrame", "protobuf", b"\xff\x00 not a FileDescriptorSet")
        cid = w.register_channel("/perception/obstacles", "protobuf", sid)
        w.add_message(cid, log_time=1, publish_time=1, data=b"\x08\x01")
        w.finish()
    return path


def _rejected(client, key, data):
    r = _upload(client, key, data)
    assert r.status_code == 201, r.text
    return wait_log(client, key, "alpha", r.json()["id"])


def test_bad_logs_are_rejected_with_a_reason_and_change_nothing_else(app_client, keys, valid_log, tmp_path):
    row, path = valid_log
    good = path.read_bytes()
    cases = {
        "truncated": (good[: len(good) // 2], "truncated"),
        "not mcap": (b"PK\x03\x04 this is a zip file, not a drive log" * 10, "not an MCAP"),
        "nan": (_nan_log(tmp_path / "nan.mcap").read_bytes(), "nan"),
        "undecodable schema": (_garbage_schema_log(tmp_path / "schema.mcap").read_bytes(), "schema"),
    }
    for name, (data, needle) in cases.items():
        bad = _rejected(app_client, keys["uploader"], data)
        assert bad["status"] == "rejected", name
        assert needle.lower() in bad["reason"].lower(), (name, bad["reason"])
    again = app_client.get(f"/v1/areas/alpha/logs/{row['id']}", headers=auth(keys["uploader"])).json()
    assert again == row


def test_missing_obstacle_channel_names_the_topics_present_and_a_fixed_reupload_validates(
        app_client, keys, areas, tmp_path):
    path = straight_line_log(tmp_path / "t.mcap", road_test_id="rt-topics")
    r = app_client.post("/v1/areas/alpha/logs?obstacles_topic=/perception/objects", headers=auth(keys["uploader"]),
                        content=path.read_bytes())
    bad = wait_log(app_client, keys["uploader"], "alpha", r.json()["id"])
    assert bad["status"] == "rejected"
    assert "/perception/objects" in bad["reason"] and "/perception/obstacles" in bad["reason"]
    # The same bytes again under the right topic: the same log, validated again, now valid.
    again = _upload(app_client, keys["uploader"], path.read_bytes())
    assert again.status_code == 200 and again.json()["id"] == bad["id"]
    fixed = wait_log(app_client, keys["uploader"], "alpha", bad["id"])
    assert fixed["status"] == "valid" and fixed["topics"]["obstacles"] == "/perception/obstacles"


def test_oversize_upload_is_413_and_leaves_no_row(app_client, keys, areas, tmp_path):
    from storage.settings import get_settings

    settings = get_settings()
    before = len(app_client.get("/v1/areas/alpha/logs", headers=auth(keys["uploader"])).json())
    old = settings.max_upload_bytes
    settings.max_upload_bytes = 1000
    try:
        def body():
            for _ in range(10):
                yield b"\0" * 500  # no Content-Length: the limit must hold while streaming

        r = app_client.post("/v1/areas/alpha/logs", headers=auth(keys["uploader"]), content=body())
    finally:
        settings.max_upload_bytes = old
    assert r.status_code == 413 and "1000" in r.json()["message"]
    after = len(app_client.get("/v1/areas/alpha/logs", headers=auth(keys["uploader"])).json())
    assert after == before
    from storage.temp_files import upload_spool_dir as spool_dir

    assert list(spool_dir(settings.home_dir).iterdir()) == []


def test_unknown_and_out_of_scope_area(app_client, keys, areas):
    assert _upload(app_client, keys["uploader"], b"x", area="nowhere").status_code == 404
    assert _upload(app_client, keys["uploader"], b"x", area="beta").status_code == 404
    assert _upload(app_client, keys["other"], b"x", area="alpha").status_code == 404


def test_a_log_written_with_the_plain_mcap_writer_is_accepted_over_http(app_client, keys, areas, tmp_path):
    frames = [{"timestamp_ns": 5 * 10**9 + k * 10**8,
               "obstacles": [obstacle_dict("ped-1", 0.1 * k, 2.0, 1.0) | {"type": "pedestrian"},
                             obstacle_dict("car-7", 20 + 0.8 * k)]} for k in range(50)]
    path = raw_json_log(tmp_path / "third-party.mcap", frames)
    r = _upload(app_client, keys["uploader"], path.read_bytes())
    row = wait_log(app_client, keys["uploader"], "alpha", r.json()["id"])
    assert row["status"] == "valid", row["reason"]
    assert row["stats"]["obstacles_by_type"] == {"vehicle": 1, "pedestrian": 1, "bicycle": 0, "unknown": 0}
    assert row["stats"]["frames"] == 50
