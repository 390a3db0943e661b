"""The map validation task: a stored upload becomes a `valid` version with its normalised lane graph,
or `rejected` with the reason. The same shape as log validation (workers/tasks.py): it takes an id,
claims the version with a conditional update, and is idempotent."""

from __future__ import annotations

import logging
import os
from pathlib import Path

from celery import Task

from storage import artifact_keys
from storage import repositories as repo
from storage.blobs import StorageError, get_blob_store
from storage.db import session_scope
from storage.settings import get_settings
from storage.temp_files import owned_tempfile, upload_spool_dir
from workers.celery_app import celery_app
from workers.map_parse import MapRejection, parse_map_file

log = logging.getLogger("fleetcast.workers")


@celery_app.task(name="fleetcast.validate_map", bind=True, acks_late=True, reject_on_worker_lost=True,
                 autoretry_for=(StorageError,), retry_backoff=2, retry_backoff_max=60, max_retries=4)
def validate_map(self: Task, map_id: str) -> None:
    """Parse a stored map upload in a bounded child process (workers/map_parse.py) and publish its lane
    graph. Storage errors are retried with backoff; past the cap the version is rejected with the reason,
    and uploading the same file again validates it again."""
    settings = get_settings()
    with session_scope() as s:
        if not repo.claim_map_validation(s, map_id):
            return  # already decided by an earlier delivery
        row = repo.map_by_id(s, map_id)
        area_id, source_key, fmt, options = row.area_id, row.source_key, row.source_format, row.import_options
    store = get_blob_store()
    fd, out_name = owned_tempfile(upload_spool_dir(settings.home_dir), "map-")
    try:
        with store.local_copy(source_key) as source:
            outcome = parse_map_file(source, Path(out_name), fmt, settings.map_parse_memory_mib,
                                     settings.map_parse_timeout_s, options)
        if isinstance(outcome, MapRejection):
            _decide(map_id, "rejected", outcome.reason)
            return
        # Content-addressed, so two versions with the same lane graph share it and nothing is overwritten.
        key = artifact_keys.map_blob(area_id, outcome.lane_graph_json)
        store.put_bytes(key, outcome.lane_graph_json)
    except StorageError as e:
        if self.request.retries >= self.max_retries:
            _decide(map_id, "rejected", f"could not be validated, storage failed: {e}; upload it again to retry")
            return
        raise
    except Exception as e:  # a parser crash must not leave the version `validating` for ever
        log.exception("map version %s: validation crashed", map_id)
        _decide(map_id, "rejected", f"internal error while validating: {type(e).__name__}")
        return
    finally:
        os.close(fd)
        os.unlink(out_name)
    _decide(map_id, "valid", None, blob_key=key, source_format=outcome.source_format, summary=outcome.summary)


def _decide(map_id: str, status: str, reason: str | None, **valid: object) -> None:
    with session_scope() as s:
        row = repo.map_by_id(s, map_id)
        row.status, row.reason = status, reason
        for name, value in valid.items():
            setattr(row, name, value)
    log.info("map version %s %s", map_id, status)
