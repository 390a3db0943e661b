"""An area's retention: the reaper deletes its logs older than `retention_days` (blob and feature tables
with them), leaves younger logs and the logs of areas without retention, and the setting is validated."""

from __future__ import annotations

from datetime import timedelta

from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.db import session_scope
from storage.models import utcnow
from tests.api.conftest import GEOFENCE, auth, wait_log
from tests.support import straight_line_log
from workers.reaper import retire_logs


def _area(app_client, admin: str, name: str, **extra) -> None:  # noqa: ANN001
    r = app_client.post("/v1/areas", headers=auth(admin), json={"name": name, "geofence": GEOFENCE,
                                                                "origin_lat": 34.14, "origin_lon": -118.36, **extra})
    assert r.status_code == 201, r.text


def _log(app_client, admin: str, area: str, path, days_old: float) -> str:  # noqa: ANN001
    r = app_client.post(f"/v1/areas/{area}/logs", headers=auth(admin), content=path.read_bytes())
    log_id = r.json()["id"]
    assert wait_log(app_client, admin, area, log_id)["status"] == "valid"
    with session_scope() as s:
        repo.log_by_id(s, log_id).created_at = utcnow() - timedelta(days=days_old)
    return log_id


def test_logs_past_their_areas_retention_are_deleted_by_the_reaper(app_client, keys, tmp_path):
    admin = keys["admin"]
    _area(app_client, admin, "retained", retention_days=30)
    _area(app_client, admin, "forever")
    logs = [straight_line_log(tmp_path / f"r{i}.mcap", n_tracks=2, seconds=4.0, road_test_id=f"rt-ret-{i}")
            for i in range(3)]
    old = _log(app_client, admin, "retained", logs[0], days_old=31)
    young = _log(app_client, admin, "retained", logs[1], days_old=29)
    kept = _log(app_client, admin, "forever", logs[2], days_old=3650)
    with session_scope() as s:
        old_blob = repo.log_by_id(s, old).blob_key
    assert get_blob_store().exists(old_blob)

    assert retire_logs(utcnow()) == 1
    assert app_client.get(f"/v1/areas/retained/logs/{old}", headers=auth(admin)).status_code == 404
    assert not get_blob_store().exists(old_blob)
    assert app_client.get(f"/v1/areas/retained/logs/{young}", headers=auth(admin)).status_code == 200
    assert app_client.get(f"/v1/areas/forever/logs/{kept}", headers=auth(admin)).status_code == 200
    assert retire_logs(utcnow()) == 0  # nothing left to do


def test_retention_is_validated_and_can_be_turned_off(app_client, keys):
    admin = keys["admin"]
    _area(app_client, admin, "ret-config")
    bad = app_client.patch("/v1/areas/ret-config", headers=auth(admin), json={"retention_days": 0})
    assert bad.status_code == 422
    on = app_client.patch("/v1/areas/ret-config", headers=auth(admin), json={"retention_days": 7})
    assert on.status_code == 200 and on.json()["retention_days"] == 7
    off = app_client.patch("/v1/areas/ret-config", headers=auth(admin), json={"retention_days": None})
    assert off.status_code == 200 and off.json()["retention_days"] is None
