"""Area deletion against the real SQLite database and blob store: jobs of other areas that need the area
refuse it, derived artifacts another area's jobs name are kept, and a purge that was lost is queued again
by the reaper, once per timeout."""

from __future__ import annotations

import json
from datetime import timedelta

import pytest

from core.models.registry import BASELINES
from core.pipeline.config import job_config
from core.pipeline.spec import JobSpec


@pytest.fixture
def settings(test_home):
    from storage.migrate import upgrade_to_head
    from storage.settings import get_settings

    s = get_settings()
    upgrade_to_head(s.database_url)
    return s


def _area(name: str) -> str:
    from storage.db import session_scope
    from storage.models import Area, utcnow

    with session_scope() as s:
        area = Area(name=f"{name}-{utcnow().timestamp()}", geofence=[[0, 0], [1, 0], [1, 1]], origin_lat=0,
                    origin_lon=0)
        s.add(area)
        s.flush()
        return area.id


def _job(area_id: str, state: str = "succeeded", output_keys: tuple[str, ...] = (), **spec_extra) -> str:
    from storage.db import session_scope
    from storage.models import Job, JobStage

    spec = {**JobSpec((), (), ("train",), job_config(list(BASELINES), None).as_dict()).as_dict(), **spec_extra}
    with session_scope() as s:
        job = Job(area_id=area_id, state=state, spec=spec)
        for k, key in enumerate(output_keys or (None,)):
            job.stages.append(JobStage(name=f"stage{k}", position=k, state=state, output_key=key))
        s.add(job)
        s.flush()
        return job.id


def _bundle(area_id: str, job_id: str) -> str:
    from storage.db import session_scope
    from storage.models import Bundle

    with session_scope() as s:
        row = Bundle(area_id=area_id, version=1, job_id=job_id, archive_key=f"bundles/{area_id}/x.tar",
                     report_key=f"bundles/{area_id}/x.report.json", sha256="0" * 64, size_bytes=1, manifest={})
        s.add(row)
        s.flush()
        return row.id


def _deleting(area_id: str):  # noqa: ANN202
    from storage import repositories as repo
    from storage.db import session_scope

    with session_scope() as s:
        area = repo.area_by_id(s, area_id)
        return None if area is None else area.deleting_since


def test_a_job_of_another_area_that_needs_the_area_refuses_its_deletion(settings):
    from workers.area_deletion import AreaInUse, begin

    area, other = _area("needed"), _area("needing")
    bundle = _bundle(area, _job(area))
    warm = _job(other, state="queued", warm_start_bundle_id=bundle)
    with pytest.raises(AreaInUse, match="1 queued or running job") as e:
        begin(area)
    assert e.value.where["jobs"] == [warm]
    assert _deleting(area) is None  # refused: the area stays in scope

    from storage import repositories as repo
    from storage.db import session_scope

    with session_scope() as s:
        repo.set_job_state(s, warm, "succeeded")
    based = _job(other, state="running", base_area_ids=[area])
    with pytest.raises(AreaInUse) as e:
        begin(area)
    assert e.value.where["jobs"] == [based]


def test_the_purge_keeps_what_another_areas_jobs_name_and_removes_the_rest(settings):
    from storage import artifact_keys
    from storage import repositories as repo
    from storage.blobs import get_blob_store
    from storage.db import session_scope
    from workers.area_deletion import purge

    store = get_blob_store()
    area, other = _area("purged"), _area("sharing")
    docs = {"models/train/own": ["models/artifacts/shared-file", "models/artifacts/own-file"],
            "models/train/both": ["models/artifacts/both-file"],
            "models/train/theirs": ["models/artifacts/shared-file"]}
    for prefix, files in docs.items():
        doc = {"models": {f"m{i}": {"artifacts": {"weights.bin": f}} for i, f in enumerate(files)}}
        store.put_bytes(f"{prefix}/models.json", json.dumps(doc).encode())
        for f in files:
            store.put_bytes(f, b"weights")
    store.put_bytes("checkpoints/models/train/own/m0.pt", b"state")
    store.put_bytes("reports/evaluate/own.json", b"{}")
    store.put_bytes("reports/evaluate/own.samples.json", b"{}")
    store.put_bytes(f"logs/{area}/abc.mcap", b"log")
    job = _job(area, output_keys=("models/train/own", "models/train/both", "reports/evaluate/own.json", "features/"))
    _job(other, output_keys=("models/train/both", "models/train/theirs"))
    stable = _bundle(area, job)
    comparison = artifact_keys.stable_comparison("reports/evaluate/own.json", stable)
    store.put_bytes(comparison, b"{}")
    with session_scope() as s:
        repo.record_channel_event(s, area, stable, "stable", "auto_promoted", "the first bundle")
        assert repo.mark_area_deleting(s, area, _now())

    purged = purge(area, settings)
    assert purged is not None and purged.blobs_removed == 7
    gone = ["models/train/own/models.json", "models/artifacts/own-file", "checkpoints/models/train/own/m0.pt",
            "reports/evaluate/own.json", "reports/evaluate/own.samples.json", f"logs/{area}/abc.mcap", comparison]
    kept = ["models/train/both/models.json", "models/artifacts/both-file", "models/artifacts/shared-file",
            "models/train/theirs/models.json"]
    assert [k for k in gone if store.exists(k)] == []
    assert [k for k in kept if not store.exists(k)] == []
    with session_scope() as s:
        assert repo.area_by_id(s, area) is None and repo.list_jobs(s, area) == []
        assert len(repo.list_jobs(s, other)) == 1
    assert purge(area, settings) is None  # a second delivery finds nothing to do


def _now():  # noqa: ANN202
    from storage.models import utcnow

    return utcnow()


def test_a_lost_purge_is_queued_again_by_the_reaper_once_per_timeout(settings):
    from storage import repositories as repo
    from storage.db import session_scope
    from workers.reaper import requeue_area_deletions

    area = _area("lost")
    now = _now()
    with session_scope() as s:
        repo.mark_area_deleting(s, area, now - timedelta(seconds=settings.stage_pickup_timeout_s + 60))
    cutoff = now - timedelta(seconds=settings.stage_pickup_timeout_s)
    assert requeue_area_deletions(cutoff, now) >= 1
    assert _naive(_deleting(area)) == _naive(now)  # its clock moved on, so the next pass leaves it
    requeue_area_deletions(cutoff, now + timedelta(seconds=1))
    assert _naive(_deleting(area)) == _naive(now)


def _naive(t):  # noqa: ANN001, ANN202 - SQLite hands back naive datetimes
    return t.replace(tzinfo=None)
