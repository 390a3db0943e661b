"""The sweeper: blobs that no row names, and temporary files of dead processes, are removed.

A blob is written before its row (a log, a map version, a feature table, an upload part), so a process
that dies between the two leaves a blob that nothing names. The sweeper removes such blobs under the
prefixes where every blob must have a row (`SWEPT`), once they are older than `sweeper_grace_s`.
Right before each removal it asks again whether a row names the blob and how old it is. A writer that
finds its blob already stored writes it again (workers/ingest.py), which makes it young, so a concurrent
upload of the same content is never left with a row whose blob was swept. Derived artifacts (models,
reports, rasters) are caches keyed by their inputs, not by rows, and are not swept.

The reaper runs it at most every `sweeper_interval_s`; its last pass is stored as a small document, which
`/metrics` reports from whichever API process is scraped."""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass

from storage import repositories as repo
from storage.blobs import BlobStore, get_blob_store
from storage.db import session_scope
from storage.settings import Settings

log = logging.getLogger("fleetcast.sweeper")
SWEPT = ("logs/", "maps/", "features/", "uploads/")
REPORT_KEY = "sweeper/last-pass.json"


@dataclass
class SweepReport:
    started_at: float = 0.0
    seconds: float = 0.0
    blobs_seen: int = 0
    blobs_removed: int = 0
    bytes_removed: int = 0
    temp_files_removed: int = 0


def last_report(store: BlobStore) -> SweepReport | None:
    if not store.exists(REPORT_KEY):
        return None
    return SweepReport(**json.loads(store.get_bytes(REPORT_KEY)))


def due(store: BlobStore, settings: Settings, now: float) -> bool:
    last = last_report(store)
    return last is None or now - last.started_at >= settings.sweeper_interval_s


def sweep(settings: Settings, temp_files_removed: int = 0, now: float | None = None) -> SweepReport:
    store = get_blob_store()
    report = SweepReport(started_at=time.time() if now is None else now, temp_files_removed=temp_files_removed)
    t0 = time.perf_counter()
    with session_scope() as s:
        named = repo.referenced_blob_keys(s)
        uploading = repo.unfinished_upload_ids(s)
    for prefix in SWEPT:
        for key, age in store.list_aged(prefix):
            report.blobs_seen += 1
            if age < settings.sweeper_grace_s or key in named or _part_of(key, uploading):
                continue
            removed = _remove_if_still_orphan(store, settings, key)
            if removed is not None:
                report.blobs_removed += 1
                report.bytes_removed += removed
    report.seconds = round(time.perf_counter() - t0, 3)
    store.put_bytes(REPORT_KEY, json.dumps(asdict(report)).encode())
    if report.blobs_removed:
        log.warning("sweeper removed %d blob(s) that no row names (%d bytes)", report.blobs_removed,
                    report.bytes_removed)
    return report


def _part_of(key: str, uploading: set[str]) -> bool:
    return key.startswith("uploads/") and key.split("/")[1] in uploading


def _remove_if_still_orphan(store: BlobStore, settings: Settings, key: str) -> int | None:
    """Removes the blob if, asked again now, no row names it and it is still old; returns its size, or
    None when it stays."""
    with session_scope() as s:
        if repo.blob_is_referenced(s, key) or _part_of(key, repo.unfinished_upload_ids(s)):
            return None
    aged = dict(store.list_aged(key.rsplit("/", 1)[0] + "/"))  # its folder: a key alone lists nothing locally
    if aged.get(key, 0.0) < settings.sweeper_grace_s:
        return None
    size = store.size(key)
    store.delete(key)
    return size
