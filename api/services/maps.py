"""Registering a spooled map upload as the area's next version. Nothing is parsed here: the version is
`received`, and a worker parses and validates it (workers/map_validation.py), as it does logs."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy.exc import IntegrityError

from api.services.queueing import enqueue_validation
from core.maps.import_options import MapImportOptions
from storage import artifact_keys
from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.db import session_scope
from storage.models import MapVersion
from workers.pipeline import enqueue_map_validation


def register_map(area_id: str, spool: Path, sha: str, fmt: str | None,
                 options: MapImportOptions | None = None) -> tuple[MapVersion, bool]:
    """Store the upload and record it as a `received` version; returns (version, created).

    The same bytes with the same import options as the newest version give that version back. If it
    was rejected, or its validation could not be queued, it is validated again under the format given
    now (the reason may have been the format, or a storage failure), so no version is ever stuck."""
    options_dict = (options or MapImportOptions()).as_dict()
    with session_scope() as s:
        newest = repo.newest_map_version(s, area_id)
        if newest is not None and newest.sha256 == sha and \
                MapImportOptions.from_dict(newest.import_options).as_dict() == options_dict:
            if newest.status in ("rejected", "received"):
                newest.status, newest.reason, newest.source_format = "received", None, fmt
                s.commit()
                _enqueue(newest.id)
            return newest, False
    key = artifact_keys.map_source_blob(area_id, sha)
    store = get_blob_store()
    if not store.exists(key):
        store.put_file(key, spool, consume=True)  # the spool file is ours to hand over
    for _attempt in range(5):
        try:
            with session_scope() as s:
                row = MapVersion(area_id=area_id, version=repo.next_map_version(s, area_id), source_format=fmt,
                                 sha256=sha, source_key=key, status="received", import_options=options_dict)
                s.add(row)
            break
        except IntegrityError:
            continue  # another upload took that version number; take the next one
    else:
        raise RuntimeError("could not allocate a map version after 5 attempts")
    _enqueue(row.id)  # only after the commit, so the worker finds the row
    return row, True


def _enqueue(map_id: str) -> None:
    enqueue_validation(enqueue_map_validation, "map version", map_id)
