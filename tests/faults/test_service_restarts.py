"""Redis or Postgres restarts while a job runs: the job recovers or fails with a reason; it never
hangs in `running`. Redis runs without persistence, the worst case (the compose file keeps an
append-only file), so a restart loses every queued message and chord counter; Postgres is stopped in
`immediate` mode, a crash as clients see it."""

from __future__ import annotations

import time

import pytest

from tests.faults.fleet import Fleet, job_body, prepare_area, wait_stage
from tests.faults.services import PrivatePostgres, PrivateRedis

pytestmark = [pytest.mark.slow]


@pytest.fixture
def services(tmp_path):
    pg = PrivatePostgres().start()
    redis = PrivateRedis(tmp_path / "redis").start()
    fleet = Fleet.create(tmp_path, pg.url, redis.url)
    try:
        fleet.start_api()
        fleet.start_worker("w")
        yield fleet, pg, redis
    finally:
        fleet.stop_all()
        redis.kill()
        pg.remove()


def _restart(which: str, pg: PrivatePostgres, redis: PrivateRedis, down_s: float = 3.0) -> None:
    if which == "redis":
        redis.kill()
        time.sleep(down_s)
        redis.start()
    else:
        pg.stop("immediate")
        time.sleep(down_s)
        pg.start()


@pytest.mark.parametrize("which", ["redis", "postgres"])
def test_a_restart_mid_train_ends_the_job_recovered_or_failed_with_a_reason(services, which):
    fleet, pg, redis = services
    ids = prepare_area(fleet)
    job = fleet.client().start_job("faults", **job_body(ids, lstm_epochs=12))
    wait_stage(fleet, job["id"], "train", min_progress=0.2)
    _restart(which, pg, redis)
    _assert_ended_cleanly(fleet.client().follow_job(job["id"], timeout_s=240))


def test_a_job_whose_queued_message_a_redis_restart_lost_is_queued_again(services):
    fleet, pg, redis = services
    ids = prepare_area(fleet)
    fleet.stop_worker("w")  # nobody takes the message before Redis loses it
    job = fleet.client().start_job("faults", **job_body(ids))
    _restart("redis", pg, redis)
    fleet.start_worker("w2")
    done = fleet.client().follow_job(job["id"], timeout_s=240)
    _assert_ended_cleanly(done)
    # The reaper noticed that no stage started within the pickup timeout and queued the job again.
    assert done["state"] == "succeeded" and done["run"] == 2, done


def _assert_ended_cleanly(done: dict) -> None:
    assert done["state"] in ("succeeded", "failed"), done
    assert all(st["state"] != "running" for st in done["stages"]), done
    if done["state"] == "failed":
        assert done["reason"], done
    else:
        assert done["bundle_id"]
