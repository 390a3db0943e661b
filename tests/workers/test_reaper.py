"""The reaper against the real SQLite database: stale heartbeats and lost stage messages end the job
with a reason; a beating stage and a fresh job are left alone; dead writers' temporaries go."""

import os
import subprocess
import sys
from datetime import timedelta
from pathlib import Path

import pytest

from core.models.registry import BASELINES
from core.pipeline.config import job_config
from core.pipeline.spec import JobSpec
from storage.blobs import LocalBlobStore
from storage.temp_files import owned_tempfile, remove_orphans


@pytest.fixture
def settings(test_home):
    from storage.migrate import upgrade_to_head
    from storage.settings import get_settings

    s = get_settings().model_copy(update={"stage_heartbeat_timeout_s": 60.0, "stage_pickup_timeout_s": 600.0})
    upgrade_to_head(s.database_url)
    return s


def _job(stage_states, job_state="running", age_s=0.0, beat_age_s=None, attempts=1, run=1, queued_age_s=None):
    from storage.db import session_scope
    from storage.models import Area, Job, JobStage, utcnow

    now = utcnow()
    with session_scope() as s:
        area = Area(name=f"reap-{id(s)}-{now.timestamp()}", geofence=[[0, 0], [1, 0], [1, 1]], origin_lat=0,
                    origin_lon=0)
        s.add(area)
        s.flush()
        spec = JobSpec((), (), tuple(name for name, _ in stage_states),
                       job_config(list(BASELINES), None).as_dict()).as_dict()
        job = Job(area_id=area.id, state=job_state, spec=spec, run=run,
                  created_at=now - timedelta(seconds=age_s), started_at=now - timedelta(seconds=age_s),
                  queued_at=now - timedelta(seconds=age_s if queued_age_s is None else queued_age_s))
        for k, (name, state) in enumerate(stage_states):
            st = JobStage(name=name, position=k, state=state, attempts=attempts if state != "queued" else 0)
            if state in ("running", "succeeded"):
                st.started_at = now - timedelta(seconds=age_s)
                st.heartbeat_at = now - timedelta(seconds=age_s if beat_age_s is None else beat_age_s)
            if state == "succeeded":
                st.finished_at = now - timedelta(seconds=age_s)
            job.stages.append(st)
        s.add(job)
        s.flush()
        return job.id


def _states(job_id):
    from storage import repositories as repo
    from storage.db import session_scope

    with session_scope() as s:
        job = repo.job_by_id(s, job_id)
        return job.state, job.reason, {st.name: (st.state, st.reason) for st in job.stages}


def _run(job_id):
    from storage import repositories as repo
    from storage.db import session_scope

    with session_scope() as s:
        return repo.job_by_id(s, job_id).run


def test_a_stage_whose_heartbeat_went_stale_is_restarted_while_it_has_attempts(settings):
    from workers.reaper import reap_once

    job = _job([("validate", "succeeded"), ("train", "running")], age_s=120, attempts=1)
    beating = _job([("validate", "succeeded"), ("train", "running")], age_s=120, beat_age_s=5)
    assert reap_once(settings).stages >= 1
    state, reason, stages = _states(job)
    # A new run from the unfinished stage; the finished one is kept, and the old run's messages are void.
    assert (state, _run(job)) == ("queued", 2)
    assert stages == {"validate": ("succeeded", None), "train": ("queued", None)}
    assert _states(beating)[0] == "running"  # it beat 5 s ago: slow, not lost
    assert reap_once(settings).stages == 0  # a second pass (or a second reaper) changes nothing


def test_a_stale_stage_out_of_attempts_fails_with_the_reason(settings):
    from workers.reaper import reap_once

    job = _job([("validate", "succeeded"), ("train", "running")], age_s=120, attempts=3)
    reap_once(settings)
    state, reason, stages = _states(job)
    assert state == "failed" and reason.startswith("stage train failed: no heartbeat from its worker for over 60 s")
    assert stages["train"][0] == "failed" and "worker died" in stages["train"][1]


def test_a_job_whose_next_stage_never_started_is_restarted_after_the_pickup_timeout(settings):
    from workers.reaper import reap_once

    lost = _job([("validate", "succeeded"), ("train", "queued")], age_s=900)
    given_up = _job([("validate", "succeeded"), ("train", "queued")], age_s=900, run=3)
    waiting = _job([("validate", "succeeded"), ("train", "queued")], age_s=30)
    queued = _job([("validate", "queued")], job_state="queued", age_s=30)
    # Restarted a moment ago: its finished stage is old, but the new run has only just been queued.
    restarted = _job([("validate", "succeeded"), ("train", "queued")], job_state="queued", age_s=900,
                     queued_age_s=5, run=2)
    reap_once(settings)
    assert (_states(restarted)[0], _run(restarted)) == ("queued", 2)
    reap_once(settings)  # the lost job, restarted by the first pass, is not reaped again at once
    assert (_states(lost)[0], _run(lost)) == ("queued", 2)
    assert (_states(lost)[0], _run(lost)) == ("queued", 2)
    state, reason, stages = _states(given_up)
    assert state == "failed" and "no stage started for over 600 s" in reason and _run(given_up) == 3
    assert _states(waiting)[0] == "running"
    assert _states(queued)[0] == "queued"


def test_temporaries_of_dead_processes_go_and_a_live_writers_stay(settings, tmp_path):
    store = LocalBlobStore(tmp_path / "store")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()
    fd, live = owned_tempfile(store.tmp, "w-")
    orphan = store.tmp / Path(live).name.replace(f".{os.getpid()}.", f".{dead}.")
    orphan.write_bytes(b"half an artifact")
    with store.writer("k/v") as fh:  # a writer that finishes leaves nothing behind
        fh.write(b"x")
    assert store.clean_temporaries() == 1
    assert not orphan.exists() and Path(live).exists()
    os.close(fd)
    assert remove_orphans(store.tmp, ("w-",)) == 0  # this process is alive: its file stays
    assert store.get_bytes("k/v") == b"x"


def test_finished_upload_sessions_are_forgotten_a_session_lifetime_after_they_finished(settings):
    from storage.db import session_scope
    from storage.models import Area, UploadSession, utcnow
    from workers.reaper import reap_once

    now = utcnow()
    old = now - timedelta(seconds=settings.upload_session_ttl_s + 60)
    with session_scope() as s:
        area = Area(name=f"forget-{now.timestamp()}", geofence=[[0, 0], [1, 0], [1, 1]], origin_lat=0, origin_lon=0)
        s.add(area)
        s.flush()
        rows = {name: UploadSession(area_id=area.id, protocol="tus", state=state, size_bytes=1, sha256="0" * 64,
                                    updated_at=at, expires_at=now + timedelta(hours=1))
                for name, state, at in [("done", "completed", old), ("failed", "failed", old),
                                        ("recent", "completed", now), ("open", "open", old)]}
        s.add_all(rows.values())
        s.flush()
        ids = {name: row.id for name, row in rows.items()}
    reap_once(settings)
    with session_scope() as s:
        left = {name for name, i in ids.items() if s.get(UploadSession, i) is not None}
    assert left == {"recent", "open"}  # an open one is the expiry's business, by its own clock
