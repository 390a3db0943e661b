"""Deleting a whole area: its logs, maps, resumable uploads, jobs and bundles, with every blob stored for
them and the derived data no other area shares.

An admin's request (`begin`) first takes the area out of every caller's scope, in one transaction with the
check that no queued or running job needs it (its own jobs, and other areas' jobs that train on its logs
or start from its bundles). From then on nothing can be read, uploaded or started in it. A worker task
(`purge`) then removes the blobs and, last, the rows, the area's own row at the very end. Every step
finds what is left from the rows that remain, so a purge that dies is simply run again: the reaper
re-queues a deletion whose area still exists after the pickup timeout. What a dead purge leaves under the
swept prefixes (logs/, maps/, features/, uploads/) the sweeper removes anyway.

Kept, because other areas may use them: feature tables of a log whose content another area also holds,
static map layers of a map another area also has, and models or reports that a job of another area
produced too (outputs are keyed by their inputs, so equal inputs give equal keys). API keys scoped to the
area by name are not touched; an area created later under the same name is visible to them again."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass

from core.errors import FleetcastError
from storage import artifact_keys
from storage import repositories as repo
from storage.blobs import BlobStore, direct_uploads, get_blob_store
from storage.db import session_scope
from storage.models import DriveLogRecord, Job, MapVersion, UploadSession, utcnow
from storage.settings import Settings
from workers.pipeline import enqueue_area_deletion

log = logging.getLogger("fleetcast.workers.area_deletion")
CANCEL_REASON = "its area is being deleted"


class AreaInUse(FleetcastError):
    """A queued or running job needs the area: deleting it would pull data from under that job."""

    kind = "area_in_use"


@dataclass(frozen=True)
class PurgedArea:
    area_id: str
    name: str
    blobs_removed: int
    rows_removed: int


def begin(area_id: str) -> bool:
    """Accept the deletion: the area leaves every scope now, and a worker is asked to purge it. False when
    its deletion had been accepted already. A broker that cannot be reached leaves the purge to the reaper."""
    with session_scope() as s:
        if not repo.mark_area_deleting(s, area_id, utcnow()):
            return False
        jobs = repo.jobs_blocking_area_deletion(s, area_id)
        if jobs:  # raised inside the transaction: the area stays as it was
            raise AreaInUse(f"{len(jobs)} queued or running job(s) need this area; cancel them or wait",
                            area=area_id, jobs=[j.id for j in jobs][:10])
    try:
        enqueue_area_deletion(area_id)
    except Exception as e:  # noqa: BLE001 - any broker failure: accepted all the same, the reaper re-queues
        log.warning("area %s: its purge could not be queued (%s); the reaper will queue it", area_id, e)
    return True


def purge(area_id: str, settings: Settings) -> PurgedArea | None:
    """Remove what is left of an area whose deletion was accepted; None when nothing is left of it."""
    store = get_blob_store()
    with session_scope() as s:
        area = repo.area_by_id(s, area_id)
        if area is None or area.deleting_since is None:
            return None
        name = area.name
        # A job created in the moment between the check and the scope change cannot run without its area.
        for job in s.query(Job).filter(Job.area_id == area_id, Job.state.in_(("queued", "running"))):
            repo.set_job_state(s, job.id, "cancelled", reason=CANCEL_REASON, only_from=("queued", "running"))
        logs = [(r.sha256, r.blob_key) for r in s.query(DriveLogRecord).filter(DriveLogRecord.area_id == area_id)]
        maps = [m.sha256 for m in s.query(MapVersion).filter(MapVersion.area_id == area_id)]
        uploads = [(u.id, u.s3_upload_id) for u in s.query(UploadSession).filter(UploadSession.area_id == area_id)]
        shared_logs = repo.shas_held_elsewhere(s, area_id, DriveLogRecord.sha256, {sha for sha, _ in logs})
        shared_maps = repo.shas_held_elsewhere(s, area_id, MapVersion.sha256, set(maps))
        shard_keys = [(sh.id, sh.blob_key) for sha in {sha for sha, _ in logs} - shared_logs
                      for sh in repo.feature_shards_of(s, sha)]
        others = repo.output_keys_outside(s, area_id)
        # Evaluations compared with the stable bundle of their time: the bundles that were ever stable.
        stables = {e.bundle_id for e in repo.channel_history(s, area_id) if e.channel == "stable"}
        outputs = {st.output_key for job in repo.list_jobs(s, area_id) for st in job.stages
                   if st.output_key and st.output_key not in others and not st.output_key.endswith("/")}
    removed = _remove_uploads(store, uploads, area_id, settings)
    prefixes = [f"logs/{area_id}/", f"maps/{area_id}/", f"bundles/{area_id}/",
                *(artifact_keys.static_layer_prefix(sha) for sha in set(maps) - shared_maps)]
    keys = [key for prefix in prefixes for key in store.list(prefix)]
    keys += [key for _, key in shard_keys] + [key for _, key in logs]
    keys += _derived_keys(store, outputs, others, stables)
    removed += _remove(store, keys, area_id)
    with session_scope() as s:
        rows = repo.delete_feature_shards(s, [shard_id for shard_id, _ in shard_keys])
        rows += repo.delete_area_rows(s, area_id)
    log.warning("deleted area %s (%s): %d blob(s), %d row(s)", name, area_id, removed, rows)
    return PurgedArea(area_id, name, removed, rows)


def _remove_uploads(store: BlobStore, uploads: list[tuple[str, str | None]], area_id: str, settings: Settings) -> int:
    removed = 0
    multipart = direct_uploads(settings) if any(s3_id for _, s3_id in uploads) else None
    for upload_id, s3_upload_id in uploads:
        removed += _remove(store, store.list(artifact_keys.upload_prefix(upload_id)), area_id)
        if s3_upload_id and multipart is not None:
            try:
                multipart.abort(artifact_keys.upload_object(upload_id), s3_upload_id)
            except Exception as e:  # noqa: BLE001 - completed or aborted before: nothing is left of it
                log.info("upload %s: its S3 multipart upload is gone already (%s)", upload_id, e)
    return removed


def _derived_keys(store: BlobStore, outputs: set[str], others: set[str], stables: set[str]) -> list[str]:
    """The blobs of the area's own stage outputs: models documents with the model files they name (unless
    another area's models name the same file), their training checkpoints, and evaluation reports with
    their samples and their comparisons with the area's stable bundles."""
    keep = set()
    for key in others:
        keep |= _artifacts_named(store, key)
    keys = []
    for key in sorted(outputs):
        keys += [k for k in _artifacts_named(store, key) if k not in keep]
        keys += store.list(f"{key}/") + store.list(f"checkpoints/{key}/")
        if key.endswith(".json"):
            keys += [key, artifact_keys.evaluation_samples(key)]
            keys += [artifact_keys.stable_comparison(key, bundle_id) for bundle_id in sorted(stables)]
    return keys


def _artifacts_named(store: BlobStore, output_key: str) -> set[str]:
    document = artifact_keys.models_document(output_key)
    if not output_key.startswith("models/") or not store.exists(document):
        return set()
    models = json.loads(store.get_bytes(document)).get("models") or {}
    return {key for doc in models.values() for key in (doc.get("artifacts") or {}).values()}


def _remove(store: BlobStore, keys: list[str], area_id: str) -> int:
    removed = 0
    for key in dict.fromkeys(keys):
        if store.exists(key):
            store.delete(key)
            removed += 1
            if removed % 1000 == 0:
                log.info("deleting area %s: %d blob(s) removed so far", area_id, removed)
                _still_deleting(area_id)
    return removed


def _still_deleting(area_id: str) -> None:
    """A long purge moves its area's clock, so the reaper does not queue a second one beside it."""
    with session_scope() as s:
        area = repo.area_by_id(s, area_id)
        if area is not None and area.deleting_since is not None:
            area.deleting_since = utcnow()
