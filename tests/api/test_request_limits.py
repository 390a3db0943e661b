"""Request bodies are bounded and the key is checked before a body is read (api/body_limit.py); every
list of a job request has a maximum; a failed statement never carries its bound values."""

from __future__ import annotations

import pytest
from sqlalchemy import text
from sqlalchemy.exc import OperationalError

from api.schemas import MAX_JOB_LOGS
from storage.db import get_engine
from tests.api.conftest import auth

JSON = {"Content-Type": "application/json"}


def test_a_body_past_the_limit_is_413_before_it_is_parsed(app_client, keys, areas):
    big = b'{"log_ids": ["' + b"a" * (2 * 1024 * 1024) + b'"]}'
    for headers in ({}, auth(keys["uploader"])):
        r = app_client.post("/v1/areas/alpha/jobs", headers={**headers, **JSON}, content=big)
        assert r.status_code == 413 and r.json()["error"] == "too_large", r.text
        assert "1048576 bytes" in r.json()["message"]


def test_a_chunked_body_is_counted_as_it_arrives(app_client, keys, areas):
    def chunks():  # no Content-Length: the client sends it chunked
        yield b'{"log_ids": ["'
        for _ in range(40):
            yield b"a" * 65536
        yield b'"]}'

    r = app_client.post("/v1/areas/alpha/jobs", headers={**auth(keys["uploader"]), **JSON}, content=chunks())
    assert r.status_code == 413 and r.json()["error"] == "too_large", r.text


def test_the_key_is_checked_before_the_body(app_client, keys, areas):
    # Not even JSON: without a key the answer is 401, not a parse error, so the body was never read.
    r = app_client.post("/v1/areas/alpha/jobs", headers=JSON, content=b"{not json")
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    r = app_client.post("/v1/areas/alpha/jobs", headers={**auth("fc_wrong"), **JSON}, content=b"{not json")
    assert r.status_code == 401 and "invalid" in r.json()["message"]
    r = app_client.post("/v1/areas/alpha/jobs", headers={**auth(keys["uploader"]), **JSON}, content=b"{not json")
    assert r.status_code == 422


@pytest.mark.parametrize(("field", "count"), [("log_ids", MAX_JOB_LOGS + 1), ("eval_log_ids", MAX_JOB_LOGS + 1),
                                              ("models", 65), ("stages", 17), ("base_areas", 9)])
def test_every_list_of_a_job_request_has_a_maximum(app_client, keys, areas, field, count):
    r = app_client.post("/v1/areas/alpha/jobs", headers=auth(keys["uploader"]),
                        json={field: [f"x{i}" for i in range(count)]})
    assert r.status_code == 422 and field in r.json()["message"] and "at most" in r.json()["message"], r.text


def test_a_failed_statement_never_carries_its_values(app_client):
    with pytest.raises(OperationalError) as failed, get_engine().connect() as conn:
        conn.execute(text("SELECT :secret FROM no_such_table"), {"secret": "fc_secret_value"})
    assert "fc_secret_value" not in str(failed.value)
    assert "no_such_table" in str(failed.value)


def test_upload_filenames_follow_the_track_id_rule(app_client, keys, areas):
    for bad in ("a\r\nb.mcap", "nul\x00.mcap", "esc\x1b[31m.mcap", "evil\u202egpj.mcap"):
        r = app_client.post("/v1/areas/alpha/logs", params={"filename": bad}, headers=auth(keys["uploader"]),
                            content=b"x")
        assert r.status_code == 422 and r.json()["error"] == "invalid_filename", (bad, r.text)
    r = app_client.post("/v1/areas/alpha/logs", params={"filename": "fahrt 日本 ✓.mcap"},
                        headers=auth(keys["uploader"]), content=b"not an mcap, rejected later")
    assert r.status_code == 201 and r.json()["filename"] == "fahrt 日本 ✓.mcap"
