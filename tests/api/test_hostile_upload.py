"""Through the API, a hostile upload (a compression bomb, under a path-traversal file name) becomes a
rejected log with the reason, stored under its hash, and changes nothing else; a map bomb becomes a
rejected map version, parsed by the worker and not by the API."""

from __future__ import annotations

from tests.api.conftest import auth, wait_log, wait_map
from tests.corpus.generate import corpus, element_bomb

BOMB = next(build for name, _, build, _ in corpus() if name == "zstd-bomb-header-says-1gib.mcap")


def test_a_hostile_upload_is_rejected_and_changes_nothing_else(app_client, keys, areas, tmp_path):
    h = auth(keys["uploader"])
    before = {r["id"]: r["status"] for r in app_client.get("/v1/areas/alpha/logs", headers=h).json()}
    r = app_client.post("/v1/areas/alpha/logs?filename=../../../etc/passwd", headers=h, content=BOMB())
    assert r.status_code == 201, r.text
    row = wait_log(app_client, keys["uploader"], "alpha", r.json()["id"])
    assert row["status"] == "rejected" and "decompresses to more" in row["reason"]
    assert row["filename"] == "../../../etc/passwd"  # kept as metadata; the stored object is named by hash
    after = {r["id"]: r["status"] for r in app_client.get("/v1/areas/alpha/logs", headers=h).json()}
    assert {k: v for k, v in after.items() if k != row["id"]} == before
    from storage.db import session_scope
    from storage.repositories import log_by_id

    with session_scope() as s:
        assert log_by_id(s, row["id"]).blob_key.endswith(f"{row['sha256']}.mcap")


def _rss_mib() -> float:
    import os

    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_a_map_bomb_is_parsed_by_the_worker_and_leaves_the_api_as_it_was(app_client, keys, areas):
    # The API runs in this process (TestClient); the worker is a process of its own. Parsing the bomb here
    # used to take gigabytes of this process's memory, and keep them.
    h = auth(keys["uploader"])
    valid_before = [m["version"] for m in app_client.get("/v1/areas/alpha/maps", headers=h).json()
                    if m["status"] == "valid"]
    bomb = element_bomb()
    rss_before = _rss_mib()
    r = app_client.put("/v1/areas/alpha/map", headers=h, content=bomb)
    assert r.status_code == 202, r.text
    assert app_client.get("/v1/areas", headers=h).status_code == 200  # answered while the worker parses
    row = wait_map(app_client, keys["uploader"], "alpha", r.json()["version"])
    assert row["status"] == "rejected" and "more XML elements than the limit" in row["reason"], row
    assert _rss_mib() - rss_before < 50
    valid_after = [m["version"] for m in app_client.get("/v1/areas/alpha/maps", headers=h).json()
                   if m["status"] == "valid"]
    assert valid_after == valid_before
