"""The stage task's claim rules, called in-process against the real SQLite database."""

import pytest
from celery.exceptions import Ignore

from core.models.registry import BASELINES
from core.pipeline.config import job_config


@pytest.fixture
def job(test_home):
    from storage.db import session_scope
    from storage.migrate import upgrade_to_head
    from storage.models import Area, Job, JobStage
    from storage.settings import get_settings

    upgrade_to_head(get_settings().database_url)
    with session_scope() as s:
        area = Area(name=f"w-{id(s)}", geofence=[[0, 0], [1, 0], [1, 1]], origin_lat=0, origin_lon=0)
        s.add(area)
        s.flush()
        row = Job(area_id=area.id, state="queued", run=2, spec={
            "train_log_ids": [], "eval_log_ids": [], "stages": ["validate"],
            "config": job_config(list(BASELINES), None).as_dict()})
        row.stages = [JobStage(name="validate", position=0)]
        s.add(row)
        s.flush()
        return row.id


def _stage(job_id):
    from storage import repositories as repo
    from storage.db import session_scope

    with session_scope() as s:
        st = repo.stage(s, job_id, "validate")
        return st.state, st.attempts, repo.job_state(s, job_id)


def test_a_message_from_an_older_run_does_nothing(job):
    from workers.tasks import run_stage

    with pytest.raises(Ignore):
        run_stage.run(job, "validate", 1, True)
    assert _stage(job) == ("queued", 0, "queued")


def test_the_current_run_claims_runs_and_finishes_the_job(job):
    from workers.tasks import run_stage

    run_stage.run(job, "validate", 2, True)
    assert _stage(job) == ("succeeded", 1, "succeeded")
    with pytest.raises(Ignore):  # a redelivery after the job ended changes nothing
        run_stage.run(job, "validate", 2, True)
    assert _stage(job) == ("succeeded", 1, "succeeded")


def test_embedded_start_fails_stages_a_previous_stop_interrupted(job):
    from api.cli.server import prepare_service
    from storage import repositories as repo
    from storage.db import session_scope
    from workers.tasks import run_stage

    with session_scope() as s:
        repo.claim_stage(s, job, "validate", 3)
        repo.set_job_state(s, job, "running")
    prepare_service(migrate=False, owns_workers=True)
    state, attempts, job_state = _stage(job)
    assert (state, job_state) == ("failed", "failed")
    with session_scope() as s:
        assert "interrupted" in repo.job_by_id(s, job).reason
    with pytest.raises(Ignore):  # the lost message, should it ever come back, changes nothing
        run_stage.run(job, "validate", 2, True)
