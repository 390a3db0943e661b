"""Through the API, a hostile upload (a compression bomb, under a path-traversal file name) becomes a
rejected log with the reason, stored under its hash, and changes nothing else."""

from __future__ import annotations

from tests.api.conftest import auth, wait_log
from tests.corpus.generate import corpus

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
