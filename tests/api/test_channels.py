"""Release channels: the first bundle of an area becomes stable; a deliberately worse one (its Kalman
filter forced to a process noise far off the tuned optimum) stays a candidate with the reason; an admin
promotes and rolls back by hand; the history is append-only; vehicles get the stable bundle."""

from __future__ import annotations

import pytest

from core.logs.writer import write_log
from core.models.registry import BASELINES
from core.sim import simulate
from tests.api.conftest import auth, wait_job, wait_log

AREA = "gamma"
GEOFENCE = [[-122.0899, 37.3816], [-122.0779, 37.3816], [-122.0779, 37.3906], [-122.0899, 37.3906]]


@pytest.fixture(scope="module")
def gamma_logs(app_client, keys, tmp_path_factory):
    h = auth(keys["admin"])
    r = app_client.post("/v1/areas", headers=h, json={"name": AREA, "geofence": GEOFENCE, "origin_lat": 37.386,
                                                      "origin_lon": -122.084})
    assert r.status_code == 201, r.text
    d = tmp_path_factory.mktemp("gamma")
    ids = []
    for seed in (21, 22, 23):
        path = d / f"g{seed}.mcap"
        write_log(path, simulate(seed, duration_s=30.0, n_vehicles=10, n_pedestrians=0))
        row = app_client.post(f"/v1/areas/{AREA}/logs", headers=h, content=path.read_bytes()).json()
        assert wait_log(app_client, keys["admin"], AREA, row["id"])["status"] == "valid"
        ids.append(row["id"])
    return ids


def _job(app_client, key, ids, config=None, models=BASELINES) -> dict:
    r = app_client.post(f"/v1/areas/{AREA}/jobs", headers=auth(key),
                        json={"log_ids": ids, "eval_log_ids": ids[2:], "models": list(models),
                              "config": config or {}})
    assert r.status_code == 202, r.text
    job = wait_job(app_client, key, r.json()["id"])
    assert job["state"] == "succeeded", job
    return job


def _stable(app_client, key) -> dict:
    return app_client.get(f"/v1/areas/{AREA}/bundles/latest", headers=auth(key)).json()


def test_a_worse_bundle_stays_a_candidate_and_admins_promote_and_roll_back(app_client, keys, gamma_logs):
    admin = keys["admin"]
    first = _job(app_client, admin, gamma_logs)
    assert _stable(app_client, admin)["id"] == first["bundle_id"]
    first_report = app_client.get(f"/v1/bundles/{first['bundle_id']}/report", headers=auth(admin)).json()
    assert first_report["promotion"] == {"promote": True, "reason": "the first bundle of the area",
                                         "stable_bundle_id": None}

    # Deliberately worse: a Kalman filter that barely lets its velocity change lags every turn.
    worse = _job(app_client, admin, gamma_logs, {"tune": {"kalman_process_noise_grid": [1e-6]}})
    stable = _stable(app_client, admin)
    assert stable["id"] == first["bundle_id"] and stable["channel"] == "stable"
    newest = app_client.get(f"/v1/areas/{AREA}/bundles/latest?channel=candidate", headers=auth(admin)).json()
    assert newest["id"] == worse["bundle_id"] and newest["channel"] == "candidate"
    assert newest["promotion"]["action"] == "kept_candidate"
    assert "worse than stable" in newest["promotion"]["reason"] and "kalman" in newest["promotion"]["reason"]
    report = app_client.get(f"/v1/bundles/{worse['bundle_id']}/report", headers=auth(admin)).json()
    assert report["promotion"]["promote"] is False and report["promotion"]["stable_bundle_id"] == first["bundle_id"]

    # An equal job is compared with the stable on its rows and promoted.
    again = _job(app_client, admin, gamma_logs, {"tune": {"seed": 1}})
    assert _stable(app_client, admin)["id"] == again["bundle_id"]

    # By hand: uploaders may not; an admin promotes the worse one, then rolls back to the one before.
    r = app_client.post(f"/v1/areas/{AREA}/bundles/{worse['bundle_id']}/promote", headers=auth(keys["uploader"]),
                        json={"reason": "try"})
    assert r.status_code in (403, 404)
    r = app_client.post(f"/v1/areas/{AREA}/bundles/{worse['bundle_id']}/promote", headers=auth(admin),
                        json={"reason": "field test of the stiff filter"})
    assert r.status_code == 200 and r.json()["channel"] == "stable"
    r = app_client.post(f"/v1/areas/{AREA}/bundles/rollback", headers=auth(admin), json={"reason": "regressed"})
    assert r.status_code == 200 and r.json()["id"] == again["bundle_id"]
    assert _stable(app_client, admin)["id"] == again["bundle_id"]

    # A second rollback goes further back, not forward to the bundle the first one left.
    r = app_client.post(f"/v1/areas/{AREA}/bundles/rollback", headers=auth(admin), json={"reason": "again"})
    assert r.status_code == 200 and r.json()["id"] == first["bundle_id"]

    history = app_client.get(f"/v1/areas/{AREA}/bundles/channels", headers=auth(admin)).json()
    assert [(e["version"], e["channel"], e["action"]) for e in history] == [
        (1, "candidate", "published"), (1, "stable", "auto_promoted"),
        (2, "candidate", "published"), (2, "candidate", "kept_candidate"),
        (3, "candidate", "published"), (3, "stable", "auto_promoted"),
        (2, "stable", "promoted"), (3, "stable", "rolled_back"), (1, "stable", "rolled_back")]
    assert [e["seq"] for e in history] == sorted(e["seq"] for e in history)
    assert history[-2]["actor"] != "system" and history[-2]["reason"] == "regressed"


def test_a_job_that_dispatches_every_role_to_a_worse_model_stays_a_candidate(app_client, keys, gamma_logs):
    # The stable bundle's vehicles run CV, the best of the baselines on these logs. The new job trains
    # the same models on the same logs (every model as good as the stable's: its own comparison passes),
    # but its dispatch sends every role to the Kalman filter. (The gate's own test sends every role to
    # CV against a stable scene model: tests/core/evaluation/test_promotion.py.)
    admin = keys["admin"]
    stable = _stable(app_client, admin)
    roles = ("vehicle_caution", "vehicle_normal", "vehicle_ignore", "pedestrian", "other")
    every_kf = {"onboard": {**{role: ["kalman"] for role in roles}, "rank_by_report": False}}
    job = _job(app_client, admin, gamma_logs, every_kf)
    report = app_client.get(f"/v1/bundles/{job['bundle_id']}/report", headers=auth(admin)).json()
    promotion = report["promotion"]
    assert _stable(app_client, admin)["id"] == stable["id"], (promotion["dispatched"],
                                                               promotion["stable_dispatched"])
    assert promotion["promote"] is False
    assert "dispatch vehicle_normal runs kalman" in promotion["reason"], promotion["reason"]
    assert "stable runs constant_velocity" in promotion["reason"]
    # The models themselves are as good as the stable's: only the dispatch failed.
    assert "kalman overall" not in promotion["reason"] and "constant_velocity overall" not in promotion["reason"]
