"""Trained models in the blob store: one JSON document per stage output (the atomic commit point) that
names each model's binary artifacts (weights, ONNX), which are stored content-addressed beforehand."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

from core.models.base import PredictionModel
from core.models.registry import model_class
from storage import artifact_keys
from storage.blobs import BlobStore


def save_models(blobs: BlobStore, prefix: str, models: dict[str, PredictionModel], extra: dict[str, Any]) -> None:
    docs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, model in models.items():
            doc = json.loads(model.export(Path(tmp) / f"{name}.json").read_text())
            refs = {}
            for filename, data in model.artifacts().items():
                key = artifact_keys.model_artifact(data)
                if not blobs.exists(key):
                    blobs.put_bytes(key, data)
                refs[filename] = key
            doc["artifacts"] = refs
            docs[name] = doc
    # One document holds every model so the stage's output appears atomically, all or nothing.
    document = json.dumps({"models": docs, **extra}, sort_keys=True).encode()
    blobs.put_bytes(artifact_keys.models_document(prefix), document)


def load_model_document(doc: dict[str, Any], files: dict[str, bytes]) -> PredictionModel:
    doc = dict(doc)
    doc.pop("artifacts", None)
    model = model_class(doc["model"]).load_document(doc)
    model.load_artifacts(files)
    return model


def load_models(blobs: BlobStore, prefix: str) -> tuple[dict[str, PredictionModel], dict[str, Any]]:
    doc = json.loads(blobs.get_bytes(artifact_keys.models_document(prefix)))
    models = {}
    for name, d in doc.pop("models").items():
        files = {fn: blobs.get_bytes(key) for fn, key in (d.get("artifacts") or {}).items()}
        models[name] = load_model_document(d, files)
    return models, doc
