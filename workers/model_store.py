"""Trained models in the blob store: one JSON document per stage output (the atomic commit point) that
names each model's binary artifacts (weights, ONNX), which are stored content-addressed beforehand."""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path
from typing import Any

from core.models.base import PredictionModel
from core.models.registry import model_class
from storage.blobs import BlobStore


def artifact_key(data: bytes) -> str:
    return f"models/artifacts/{hashlib.sha256(data).hexdigest()}"


def save_models(blobs: BlobStore, prefix: str, models: dict[str, PredictionModel], extra: dict[str, Any]) -> None:
    docs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, model in models.items():
            doc = json.loads(model.export(Path(tmp) / f"{name}.json").read_text())
            refs = {}
            for filename, data in model.artifacts().items():
                key = artifact_key(data)
                if not blobs.exists(key):
                    blobs.put_bytes(key, data)
                refs[filename] = key
            doc["artifacts"] = refs
            docs[name] = doc
    # One document holds every model so the stage's output appears atomically, all or nothing.
    blobs.put_bytes(f"{prefix}/models.json", json.dumps({"models": docs, **extra}, sort_keys=True).encode())


def load_model_document(doc: dict[str, Any], files: dict[str, bytes]) -> PredictionModel:
    doc = dict(doc)
    doc.pop("artifacts", None)
    model = model_class(doc["model"]).load_document(doc)
    model.load_artifacts(files)
    return model


def load_models(blobs: BlobStore, prefix: str) -> tuple[dict[str, PredictionModel], dict[str, Any]]:
    doc = json.loads(blobs.get_bytes(f"{prefix}/models.json"))
    models = {}
    for name, d in doc.pop("models").items():
        files = {fn: blobs.get_bytes(key) for fn, key in (d.get("artifacts") or {}).items()}
        models[name] = load_model_document(d, files)
    return models, doc
