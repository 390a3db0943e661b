"""Stage tasks called in-process, one by one, against the real SQLite database and local storage:
this pins down what happens between stages (cancellation, redelivery) without timing games."""

import hashlib

import pytest
from celery.exceptions import Ignore

from core.models.registry import BASELINES
from core.pipeline.config import job_config
from tests.support import straight_line_log
from workers.stage_registry import STAGE_NAMES as STAGES
from workers.stage_registry import per_log_stages

PER_LOG_STAGES = [st.name for st in per_log_stages()]


@pytest.fixture
def job_id(test_home, tmp_path):
    from storage import artifact_keys
    from storage.blobs import get_blob_store
    from storage.db import session_scope
    from storage.migrate import upgrade_to_head
    from storage.models import Area, DriveLogRecord, Job, JobStage, JobStagePart
    from storage.settings import get_settings

    upgrade_to_head(get_settings().database_url)
    store = get_blob_store()
    with session_scope() as s:
        area = Area(name=f"inproc-{tmp_path.name[-20:]}".lower(), geofence=[[0, 0], [1, 0], [1, 1]],
                    origin_lat=0, origin_lon=0)
        s.add(area)
        s.flush()
        ids = []
        for i in range(2):
            path = straight_line_log(tmp_path / f"l{i}.mcap", n_tracks=2 + i, road_test_id=f"rt-ip-{i}")
            sha = hashlib.sha256(path.read_bytes()).hexdigest()
            store.put_file(artifact_keys.log_blob(area.id, sha), path)
            row = DriveLogRecord(area_id=area.id, sha256=sha, size_bytes=path.stat().st_size,
                                 blob_key=artifact_keys.log_blob(area.id, sha), status="valid",
                                 road_test_id=f"rt-ip-{i}")
            s.add(row)
            s.flush()
            ids.append(row.id)
        job = Job(area_id=area.id, state="queued", run=1, spec={
            "train_log_ids": ids[:1], "eval_log_ids": ids[1:], "stages": list(STAGES),
            "config": job_config(list(BASELINES), None).as_dict()})
        job.stages = [JobStage(name=n, position=i) for i, n in enumerate(STAGES)]
        s.add(job)
        s.flush()
        s.add_all(JobStagePart(job_id=job.id, stage=n, log_id=i) for n in PER_LOG_STAGES for i in ids)
        return job.id


def run_in_process(job_id, stage, last=False):
    """What the Celery canvas does for one stage, called directly: per-log stages run each part, then
    the chord body."""
    from storage import repositories as repo
    from storage.db import session_scope
    from workers.tasks import finish_stage_parts, run_stage, run_stage_part

    if stage in PER_LOG_STAGES:
        with session_scope() as s:
            job = repo.job_by_id(s, job_id)
            log_ids = job.spec["train_log_ids"] + job.spec["eval_log_ids"]
        results = [run_stage_part.run(job_id, stage, 1, log_id) for log_id in log_ids]
        return finish_stage_parts.run(results, job_id, stage, 1, last)
    return run_stage.run(job_id, stage, 1, last)


def _job(job_id):
    from storage import repositories as repo
    from storage.db import session_scope

    with session_scope() as s:
        job = repo.job_by_id(s, job_id)
        return job.state, job.bundle_id, {st.name: st.state for st in job.stages}


def test_a_job_cancelled_while_packaging_publishes_no_bundle_and_leaves_no_archive(job_id, monkeypatch):
    from api.services.jobs import cancel_job
    from storage import repositories as repo
    from storage.blobs import get_blob_store
    from storage.db import session_scope
    from workers import package
    from workers.tasks import run_stage

    for name in STAGES[:-1]:
        run_in_process(job_id, name)
    with session_scope() as s:
        area_id = repo.job_by_id(s, job_id).area_id
    before = get_blob_store().list(f"bundles/{area_id}")
    build_summary = package._metrics_summary

    def cancel_midway(report):  # the cancel request lands while the archive is being built
        with session_scope() as s:
            cancel_job(s, repo.job_by_id(s, job_id))
        return build_summary(report)

    monkeypatch.setattr(package, "_metrics_summary", cancel_midway)
    with pytest.raises(Ignore):
        run_stage.run(job_id, "package", 1, True)
    state, bundle_id, stages = _job(job_id)
    assert state == "cancelled" and bundle_id is None
    assert stages["package"] == "cancelled" and stages["evaluate"] == "succeeded"
    assert get_blob_store().list(f"bundles/{area_id}") == before


def test_redelivered_stages_reuse_their_work_and_one_bundle_is_made(job_id):
    from storage import repositories as repo
    from storage.db import session_scope
    from workers.tasks import run_stage

    for name in STAGES:
        run_in_process(job_id, name, name == "package")
    state, bundle_id, _ = _job(job_id)
    assert state == "succeeded" and bundle_id
    with pytest.raises(Ignore):  # a late redelivery of package after the job ended
        run_stage.run(job_id, "package", 1, True)
    from storage.blobs import get_blob_store
    from storage.feature_store import FeatureStore

    with session_scope() as s:
        job = repo.job_by_id(s, job_id)
        shas = [repo.log_by_id(s, i).sha256 for i in job.spec["train_log_ids"] + job.spec["eval_log_ids"]]
    store = FeatureStore(get_blob_store())
    hashes = {}
    for sub in ("labels", "history", "pedestrian"):
        (shard,) = [sh for sh in store.shards(sub, store_hash(store, sub, shas[0]))
                    if sh.log_sha256 == shas[0]]
        hashes[sub] = shard.config_hash
    ds = store.dataset(hashes, shas)  # every sub-key of every log joins on the same keys
    assert len(ds) == (2 + 3) * 120
    assert not ds[len(ds) - 1].features["pedestrian"]["neighbour_valid"].any()  # vehicles only
    with session_scope() as s:
        job = repo.job_by_id(s, job_id)
        assert [b.id for b in repo.list_bundles(s, job.area_id)] == [bundle_id]


def test_parts_of_a_fanned_out_stage_add_up_and_the_stage_waits_for_all(job_id):
    from storage import repositories as repo
    from storage.db import session_scope
    from workers.tasks import finish_stage_parts, run_stage_part

    run_in_process(job_id, "validate")
    with session_scope() as s:
        job = repo.job_by_id(s, job_id)
        first, second = job.spec["train_log_ids"] + job.spec["eval_log_ids"]
    assert run_stage_part.run(job_id, "annotate", 1, first) == "done"
    with session_scope() as s:
        st = repo.stage(s, job_id, "annotate")
        assert st.state == "running" and st.progress == 0.5 and st.counters["logs_done"] == 1
    with pytest.raises(Ignore):  # the chord body with a part not done does not close the stage
        finish_stage_parts.run(["done", "skipped"], job_id, "annotate", 1, False)
    assert run_stage_part.run(job_id, "annotate", 1, second) == "done"
    assert run_stage_part.run(job_id, "annotate", 1, second) == "done"  # a redelivery reuses the work
    finish_stage_parts.run(["done", "done"], job_id, "annotate", 1, False)
    with session_scope() as s:
        st = repo.stage(s, job_id, "annotate")
        assert st.state == "succeeded" and st.attempts == 1
        assert st.counters["samples_annotated"] == (2 + 3) * 120 and st.counters["logs_total"] == 2


def store_hash(store, subkey, log_sha):
    """The config hash under which `subkey` was stored for a log (read back from the shard index)."""
    from sqlalchemy import select

    from storage.db import session_scope
    from storage.models import FeatureShard

    with session_scope() as s:
        return s.scalar(select(FeatureShard.config_hash).where(
            FeatureShard.subkey == subkey, FeatureShard.log_sha256 == log_sha))
