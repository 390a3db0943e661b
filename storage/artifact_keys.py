"""Every blob-store key and feature-store address the service writes, in one place.

Keys derive from content and inputs, never from job ids, so a redelivered task, a retry or a later job
with the same inputs finds the finished artifact (docs/architecture.md, "Idempotency"). A stage asks
here where its output goes and where its inputs are; no stage computes another stage's keys.

`code_version` is part of every derived artifact's hash: a new release recomputes, never reuses.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence

from core import __version__ as code_version
from core.labels.annotate import MAP_SUB_KEYS
from core.pipeline.config import JobConfig, config_hash

FEATURES_PREFIX = "features"


# Uploads
def log_blob(area_id: str, sha256: str) -> str:
    return f"logs/{area_id}/{sha256}.mcap"


def upload_prefix(upload_id: str) -> str:
    """Everything a resumable upload stores before it becomes a log (its parts, or its S3 object)."""
    return f"uploads/{upload_id}/"


def upload_part(upload_id: str, offset: int) -> str:
    """One tus PATCH body, named by the offset it starts at: sorted names are the file's order."""
    return f"{upload_prefix(upload_id)}part-{offset:015d}"


def upload_object(upload_id: str) -> str:
    """An S3 multipart upload's object, assembled by the bucket, until a worker has verified it."""
    return f"{upload_prefix(upload_id)}object"


def map_source_blob(area_id: str, sha256: str) -> str:
    """A map upload as it was sent, before validation."""
    return f"maps/{area_id}/source/{sha256}"


def map_blob(area_id: str, normalised: bytes) -> str:
    return f"maps/{area_id}/{hashlib.sha256(normalised).hexdigest()}.json"


# Feature store: one table per (sub-key, log, config hash)
def feature_shard(sub_key: str, log_sha256: str, config_hash_: str, prefix: str = FEATURES_PREFIX) -> str:
    return f"{prefix}/{sub_key}/{log_sha256}/{config_hash_}.npz"


def feature_hashes(cfg: JobConfig, topics: Mapping[str, str], map_sha256: str | None) -> dict[str, str]:
    """Sub-key → config hash of one log's feature tables: what annotate and extract write and what the
    model stages read. The map-derived sub-keys exist only when the job has a map."""
    doc = cfg.as_dict()
    hashes = {"labels": config_hash("labels", code_version, doc["annotate"], topics),
              "history": config_hash("history", code_version, doc["history"], topics),
              "pedestrian": config_hash("pedestrian", code_version, doc["pedestrian"], topics)}
    if map_sha256 is not None:
        scene = config_hash("scene", code_version, doc["labels"], map_sha256, topics)
        hashes.update(dict.fromkeys(MAP_SUB_KEYS, scene))
    return hashes


def static_layer_prefix(map_sha256: str) -> str:
    """Every cached static layer of one map, whatever its raster config (what deleting the map removes)."""
    return f"raster/static/{map_sha256}/"


def static_layer_blob(map_sha256: str, layer_key: str) -> str:
    """The rasterizer's static map layer (core.raster.static_layer_key names it)."""
    return f"{static_layer_prefix(map_sha256)}{layer_key}.layer"


# Models, evaluation
def models_prefix(stage: str, cfg: JobConfig, train_logs: Sequence[tuple[str, Mapping[str, str]]],
                  warm_start_bundle_id: str | None, map_sha256s: Sequence[str | None] = ()) -> str:
    """Where the train or tune stage's models go: every model of the job, by config and training logs
    (`train_logs`: (sha256, topics) per log, in the job's order) and the map each log is read on."""
    h = config_hash(stage, code_version, cfg.as_dict(), sorted(sha for sha, _ in train_logs),
                    [dict(topics) for _, topics in train_logs], warm_start_bundle_id, list(map_sha256s))
    return f"models/{stage}/{h}"


def models_document(prefix: str) -> str:
    """The one document per models prefix that names every model's artifacts: the stage's commit point."""
    return f"{prefix}/models.json"


def model_artifact(data: bytes) -> str:
    """A model's binary file (weights, ONNX), stored by content."""
    return f"models/artifacts/{hashlib.sha256(data).hexdigest()}"


def checkpoint(models_prefix_: str, model: str) -> str:
    """A learned model's per-epoch training state while its train stage runs."""
    return f"checkpoints/{models_prefix_}/{model}.pt"


def evaluation_report(tune_prefix: str, eval_sha256s: Sequence[str]) -> str:
    return f"reports/evaluate/{config_hash('evaluate', tune_prefix, sorted(eval_sha256s))}.json"


def evaluation_samples(evaluation_key: str) -> str:
    """The evaluation's sample predictions, beside its metrics (same inputs, same hash)."""
    return evaluation_key.removesuffix(".json") + ".samples.json"


def stable_comparison(evaluation_key: str, stable_bundle_id: str) -> str:
    """The area's stable bundle evaluated on the same held-out rows, for promotion."""
    return f"reports/stable/{config_hash('stable', evaluation_key, stable_bundle_id)}.json"


# Bundles
def bundle_archive(area_id: str, sha256: str) -> str:
    return f"bundles/{area_id}/{sha256}.tar"


def bundle_report(area_id: str, sha256: str) -> str:
    return f"bundles/{area_id}/{sha256}.report.json"


def bundle_samples(report_key: str) -> str:
    """The sample predictions stored beside a bundle's report (the dashboard reads them)."""
    return report_key.removesuffix(".report.json") + ".samples.json"


def bundle_signature(archive_key: str) -> str:
    """The manifest signature stored beside a bundle archive."""
    return archive_key.removesuffix(".tar") + ".sig.json"

