"""A worker is SIGKILLed mid-`train` on the production path (Postgres, Redis). Redis would hand its
unacked message back only after the visibility timeout (hours, longer than any stage); the reaper
sees the stage's heartbeat stop first and queues the stage again, another worker takes it and resumes
from the last epoch's checkpoint, the job succeeds with exactly one bundle version, and the store holds
no orphaned artifacts."""

from __future__ import annotations

import pytest

from tests.faults.fleet import Fleet, job_body, prepare_area, stage_of, wait_stage
from tests.faults.orphans import orphans
from tests.faults.services import PrivatePostgres, PrivateRedis

pytestmark = [pytest.mark.slow]


@pytest.fixture
def fleet(tmp_path):
    pg = PrivatePostgres().start()
    redis = PrivateRedis(tmp_path / "redis").start()
    fleet = Fleet.create(tmp_path, pg.url, redis.url, FLEETCAST_TRAIN_QUEUE="gpu")
    try:
        fleet.start_api()
        fleet.start_worker("cpu", "cpu")
        yield fleet
    finally:
        fleet.stop_all()
        redis.kill()
        pg.remove()


def test_a_worker_killed_mid_train_is_replaced_and_the_job_succeeds_once(fleet):
    ids = prepare_area(fleet)
    fleet.start_worker("gpu-a", "gpu")
    job = fleet.client().start_job("faults", **job_body(ids, lstm_epochs=12))
    wait_stage(fleet, job["id"], "train", min_progress=0.2)
    fleet.kill_worker("gpu-a")
    fleet.start_worker("gpu-b", "gpu")

    done = fleet.client().follow_job(job["id"], timeout_s=240)
    assert done["state"] == "succeeded", (done, fleet.worker_log("gpu-b"))
    train = stage_of(done, "train")
    assert train["attempts"] == 2 and done["run"] == 2  # the killed attempt and the one the reaper queued
    bundles = fleet.client().get("/v1/areas/faults/bundles")
    assert [b["version"] for b in bundles] == [1]
    assert orphans(fleet.home) == []
