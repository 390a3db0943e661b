"""Deleting a drive log and what was derived from it: its blob, and its feature tables and their index
rows unless another log (of any area) has the same content, since feature tables are keyed by content.

The row goes first, in one transaction with the check that no queued or running job reads the log; the
blobs go after it. A crash in between leaves blobs that nothing references, never a row whose blob is
gone. Bundles already built stay as they are: their manifest keeps the ids and hashes of the logs they
were trained and evaluated on, and the report marks the ones deleted since (api/routers/bundles.py)."""

from __future__ import annotations

import logging
from dataclasses import dataclass

from core.errors import FleetcastError
from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.db import session_scope

log = logging.getLogger("fleetcast.workers.deletion")


class LogInUse(FleetcastError):
    """A queued or running job reads the log: deleting it would change that job's data mid-run."""

    kind = "log_in_use"


@dataclass(frozen=True)
class DeletedLog:
    log_id: str
    sha256: str
    blobs_removed: int
    feature_tables_removed: int


def delete_log(log_id: str) -> DeletedLog | None:
    """Delete the log and its derived data; None when it does not exist (deleting twice is no error)."""
    with session_scope() as s:
        row = repo.log_by_id(s, log_id)
        if row is None:
            return None
        jobs = repo.jobs_using_log(s, log_id)
        if jobs:
            raise LogInUse(f"log {log_id} is read by {len(jobs)} queued or running job(s); cancel them or wait",
                           log=log_id, jobs=[j.id for j in jobs][:10])
        sha, blob_key = row.sha256, row.blob_key
        s.delete(row)
        s.flush()
        shared = repo.count_logs_with_sha(s, sha) > 0
        shards = [] if shared else repo.feature_shards_of(s, sha)
        shard_keys = [sh.blob_key for sh in shards]
        for sh in shards:
            s.delete(sh)
    store = get_blob_store()
    removed = 0
    for key in [blob_key, *shard_keys]:
        if store.exists(key):
            store.delete(key)
            removed += 1
    log.info("deleted log %s (%s): %d blob(s), %d feature table(s)", log_id, sha, removed, len(shard_keys))
    return DeletedLog(log_id, sha, removed, len(shard_keys))
