"""The reaper: no job hangs in `running`. It fails stages whose heartbeat went stale (their worker
died or lost the database for longer than the timeout) and jobs that waited too long for their next
stage to start (its message was lost), each with a reason that says so, then restarts such a job
from its unfinished stages while the stage has attempts left (`stage_max_attempts`): a worker that
vanished is replaced by whichever worker takes the new message, and finished work is reused. It also
removes the temporary files of processes that died on this host. Every change is conditional, so any
number of API processes may run it at once."""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from datetime import datetime, timedelta

from storage import repositories as repo
from storage.db import session_scope
from storage.models import utcnow
from storage.settings import Settings
from storage.temp_files import clean_upload_spool
from workers.pipeline import BrokerUnavailable, RestartRefused, restart_job

log = logging.getLogger("fleetcast.reaper")


@dataclass(frozen=True, slots=True)
class Reaped:
    stages: int = 0
    jobs: int = 0
    temp_files: int = 0
    uploads_expired: int = 0
    uploads_requeued: int = 0
    logs_retired: int = 0
    blobs_swept: int = 0


def reap_once(settings: Settings, now: datetime | None = None) -> Reaped:
    now = now or utcnow()
    stale_cutoff = now - timedelta(seconds=settings.stage_heartbeat_timeout_s)
    stall_cutoff = now - timedelta(seconds=settings.stage_pickup_timeout_s)
    stages = jobs = 0
    with session_scope() as s:
        for st in repo.stale_stages(s, stale_cutoff):
            reason = (f"no heartbeat from its worker for over {settings.stage_heartbeat_timeout_s:g} s "
                      "(the worker died or lost the database)")
            if repo.fail_stale_stage(s, st.id, stale_cutoff, reason):
                stages += 1
                _restart_or_leave(s, st.job_id, f"stage {st.name}: {reason}",
                                  st.attempts < settings.stage_max_attempts, settings)
    with session_scope() as s:
        for job in repo.stalled_jobs(s, stall_cutoff):
            reason = (f"no stage started for over {settings.stage_pickup_timeout_s:g} s (its task was lost, "
                      "perhaps by a broker restart, or no worker serves its queue)")
            if repo.fail_stalled_job(s, job.id, stall_cutoff, reason):
                jobs += 1
                _restart_or_leave(s, job.id, reason, job.run < settings.stage_max_attempts, settings)
    expired, requeued = reap_uploads(settings, now)
    requeue_area_deletions(stall_cutoff, now)
    retired = retire_logs(now)
    temp = clean_temporaries(settings)
    swept = 0
    from storage.blobs import get_blob_store
    from workers import sweeper

    if sweeper.due(get_blob_store(), settings, now.timestamp()):
        swept = sweeper.sweep(settings, temp, now.timestamp()).blobs_removed
    return Reaped(stages, jobs, temp, expired, requeued, retired, swept)


def retire_logs(now: datetime) -> int:
    """Logs past their area's retention are deleted with what was derived from them; one that a running
    job reads waits for the next pass."""
    from workers.log_deletion import LogInUse, delete_log

    with session_scope() as s:
        due = [row.id for row in repo.logs_past_retention(s, now)]
    retired = 0
    for log_id in due:
        try:
            retired += delete_log(log_id) is not None
        except LogInUse as e:
            log.info("retention: %s", e)
    if retired:
        log.warning("retention: deleted %d log(s) past their area's retention", retired)
    return retired


def requeue_area_deletions(cutoff: datetime, now: datetime) -> int:
    """An area still there a pickup timeout after its deletion was queued lost its purge (the broker was
    down, or the worker died): queue it again, once per timeout."""
    from workers.pipeline import enqueue_area_deletion

    with session_scope() as s:
        due = []
        for area in repo.areas_being_deleted(s, cutoff):
            area.deleting_since = now
            due.append(area.id)
    for area_id in due:
        try:
            enqueue_area_deletion(area_id)
            log.warning("area %s: its deletion was not finished; queued again", area_id)
        except Exception as e:  # noqa: BLE001 - the broker is down: the next pass tries again
            log.warning("area %s: could not queue its deletion again: %s", area_id, e)
    return len(due)


def reap_uploads(settings: Settings, now: datetime) -> tuple[int, int]:
    """Unfinished resumable uploads past their expiry lose their stored parts (and their S3 multipart
    upload); finished ones whose verification task was lost are queued again."""
    from storage import artifact_keys
    from storage.blobs import direct_uploads, get_blob_store
    from workers.pipeline import enqueue_upload_assembly

    with session_scope() as s:
        expired = [(u.id, u.s3_upload_id) for u in repo.expire_uploads(s, now)]
        # Sessions expired on an earlier pass had their parts removed then; a day on, the rows go too.
        repo.forget_finished_uploads(s, now - timedelta(seconds=settings.upload_session_ttl_s))
    store = get_blob_store()
    for upload_id, s3_upload_id in expired:
        for key in store.list(artifact_keys.upload_prefix(upload_id)):
            store.delete(key)
        multipart = direct_uploads(settings) if s3_upload_id else None
        if multipart is not None:
            try:
                multipart.abort(artifact_keys.upload_object(upload_id), s3_upload_id)
            except Exception as e:  # noqa: BLE001 - already aborted or gone: nothing is left to remove
                log.warning("upload %s: abort of its S3 multipart upload failed: %s", upload_id, e)
    cutoff = now - timedelta(seconds=settings.stage_heartbeat_timeout_s)
    with session_scope() as s:
        stale = []
        for u in repo.stale_assemblies(s, cutoff):
            u.updated_at = now  # one re-queue per timeout, not one per pass while it runs
            stale.append(u.id)
    requeued = 0
    for upload_id in stale:
        try:
            enqueue_upload_assembly(upload_id)
            requeued += 1
        except Exception as e:  # noqa: BLE001 - the broker is down: the next pass tries again
            log.warning("upload %s: could not queue its verification again: %s", upload_id, e)
    return len(expired), requeued


def _restart_or_leave(session, job_id: str, reason: str, may_restart: bool, settings: Settings) -> None:  # noqa: ANN001
    """Within its attempts a reaped job starts again from its unfinished stages, as a retry would; past
    them it stays failed, with the reason. The failure and the restart commit together, so a client
    following the job never sees it fail in between."""
    job = repo.job_by_id(session, job_id)
    session.refresh(job)  # this transaction's own update failed it
    if not may_restart:
        log.warning("reaped job %s, attempts used up, left failed: %s", job_id, reason)
        return
    try:
        restart_job(session, job, settings)
        log.warning("reaped job %s (%s); restarted as run %d", job_id, reason, job.run)
    except (RestartRefused, BrokerUnavailable) as e:
        log.warning("reaped job %s (%s); not restarted: %s", job_id, reason, e)


def clean_temporaries(settings: Settings) -> int:
    """Partial uploads and blob-store temporaries whose process died."""
    from storage.blobs import get_blob_store

    return clean_upload_spool(settings.home_dir) + get_blob_store().clean_temporaries()


class ReaperThread:
    """Runs `reap_once` every `reaper_interval_s` in a daemon thread of a long-lived process."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="reaper", daemon=True)

    def start(self) -> ReaperThread:
        if self.settings.reaper_interval_s > 0:
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()

    def _run(self) -> None:
        while not self._stop.wait(self.settings.reaper_interval_s):
            try:
                reap_once(self.settings)
            except Exception as e:  # the database is down: try again next time
                log.warning("reaper pass failed: %s: %s", type(e).__name__, e)
