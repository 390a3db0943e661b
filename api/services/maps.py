"""Map versions: parse, validate and normalise an upload, then publish it as the area's next version.

Runs in a worker thread with its own transaction: parsing is CPU work and the database calls block, so
none of it may run on the event loop.
"""

from __future__ import annotations

import hashlib

from sqlalchemy.exc import IntegrityError

from core.maps.io import detect_format, load_map, map_summary
from core.maps.json_format import dump_lane_graph_json
from storage import artifact_keys
from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.db import session_scope
from storage.models import MapVersion


def publish_map(area_id: str, data: bytes, fmt: str | None) -> tuple[MapVersion, bool]:
    """Returns (version, created). The same bytes as the latest version give that version back."""
    sha = hashlib.sha256(data).hexdigest()
    with session_scope() as s:
        latest = repo.latest_map(s, area_id)
        if latest is not None and latest.sha256 == sha:
            return latest, False
    graph = load_map(data, fmt)  # raises MapImportError naming the element; nothing is written before
    normalised = dump_lane_graph_json(graph)
    # Content-addressed, so two racing uploads can never overwrite each other's lane graph.
    key = artifact_keys.map_blob(area_id, normalised)
    get_blob_store().put_bytes(key, normalised)
    summary = map_summary(graph)
    for _attempt in range(5):
        try:
            with session_scope() as s:
                row = MapVersion(area_id=area_id, version=repo.next_map_version(s, area_id),
                                 source_format=fmt or detect_format(data), sha256=sha, blob_key=key, summary=summary)
                s.add(row)
            return row, True
        except IntegrityError:
            continue  # another upload took that version number; take the next one
    raise RuntimeError("could not allocate a map version after 5 attempts")
