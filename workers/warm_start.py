"""Warm starts: a job may name another area's bundle; its models seed training here (where the
architecture matches) and are evaluated zero-shot on this area's held-out rows."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from core.bundles.archive import read_verified_bundle
from core.errors import ConfigError
from core.models.base import PredictionModel
from storage.blobs import BlobStore
from storage.db import session_scope
from storage.models import Bundle
from workers.context import StageContext
from workers.model_store import load_model_document


def source_models(ctx: StageContext) -> dict[str, PredictionModel] | None:
    bundle_id = ctx.spec.warm_start_bundle_id
    if not bundle_id:
        return None
    with session_scope() as s:
        row = s.get(Bundle, bundle_id)
        if row is None:
            raise ConfigError("warm-start bundle no longer exists", bundle=bundle_id, job=ctx.job_id)
        key = row.archive_key
    return models_from_archive(ctx.blobs, key)


def models_from_archive(blobs: BlobStore, archive_key: str) -> dict[str, PredictionModel]:
    """The models of the bundle archive stored at `archive_key`, after checking its hashes."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bundle.tar"
        path.write_bytes(blobs.get_bytes(archive_key))
        manifest, files = read_verified_bundle(path)
    return models_from_bundle(manifest, files)


def models_from_bundle(manifest: dict, files: dict[str, bytes]) -> dict[str, PredictionModel]:
    models = {}
    for name, entry in manifest["models"].items():
        doc = json.loads(files[entry["path"]])
        artifacts = {fn: files[p] for fn, p in (entry.get("artifacts") or {}).items()}
        models[name] = load_model_document(doc, artifacts)
    return models
