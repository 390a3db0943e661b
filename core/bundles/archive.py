"""Building and verifying bundle archives.

A bundle is a tar archive: `manifest.json` (canonical JSON), the model files it lists with their length
and sha256, and `report.json`. Verification recomputes every hash, so a truncated or altered archive is
refused before anything in it is used.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tarfile
import tempfile
from pathlib import Path
from typing import Any

from core.errors import BundleError

MANIFEST_NAME = "manifest.json"
SIGNATURE_NAME = "manifest.sig"
REPORT_NAME = "report.json"
BUNDLE_FORMAT_VERSION = 2  # 2: manifest.sig (Ed25519) and `expires`


def canonical_json(doc: Any) -> bytes:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path, chunk: int = 1024 * 1024) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def model_entries(models: dict[str, Any], tmp_dir: Path) -> tuple[dict[str, bytes], dict[str, Any]]:
    """The archive files and manifest entries of trained models (core.models.base.PredictionModel):
    each model's self-describing JSON, its artifacts (ONNX graph, weights) and their signature."""
    files: dict[str, bytes] = {}
    entries: dict[str, Any] = {}
    for name, model in models.items():
        files[f"models/{name}.json"] = model.export(Path(tmp_dir) / f"{name}.json").read_bytes()
        artifacts = {fn: f"models/{name}/{fn}" for fn in model.artifacts()}
        for fn, data in model.artifacts().items():
            files[artifacts[fn]] = data
        entries[name] = {"path": f"models/{name}.json", "output": str(model.output),
                         "backend": "onnx" if "model.onnx" in artifacts else "numpy",
                         "consumes": list(model.consumes), "artifacts": artifacts,
                         "signature": model.params.get("signature")}
    return files, entries


def _add_bytes(tar: tarfile.TarFile, name: str, data: bytes) -> None:
    info = tarfile.TarInfo(name)
    info.size = len(data)
    info.mtime = 0  # reproducible archives: the same content gives the same bytes
    info.mode = 0o644
    tar.addfile(info, io.BytesIO(data))


def write_bundle(
    out_path: Path, manifest: dict[str, Any], model_files: dict[str, bytes], report: dict[str, Any],
    signing_key: Any = None,
) -> dict[str, Any]:
    """Write the archive atomically; model entries in the manifest get path, length and sha256.

    `manifest["models"]` maps model name → entry; each entry's `path` must be a key of `model_files`.
    With a `signing_key` (core.bundles.signing.SigningKey) the canonical manifest bytes are signed into
    `manifest.sig`. Returns the final manifest.
    """
    manifest = json.loads(json.dumps(manifest))
    manifest["format_version"] = BUNDLE_FORMAT_VERSION
    for name, entry in manifest.get("models", {}).items():
        path = entry.get("path")
        if path not in model_files:
            raise BundleError("manifest names a model file that is not in the bundle", model=name, path=path)
        entry["length"] = len(model_files[path])
        entry["sha256"] = sha256_bytes(model_files[path])
    # Every file of the archive, the models' ONNX graphs and weights included, with its length and hash.
    manifest["files"] = {path: {"length": len(data), "sha256": sha256_bytes(data)}
                         for path, data in model_files.items()}
    report_bytes = canonical_json(report)
    manifest["report"] = {"path": REPORT_NAME, "length": len(report_bytes), "sha256": sha256_bytes(report_bytes)}
    out_path = Path(out_path)
    fd, tmp = tempfile.mkstemp(dir=out_path.parent, prefix=".bundle-")
    try:
        with os.fdopen(fd, "wb") as fh, tarfile.open(fileobj=fh, mode="w") as tar:
            manifest_bytes = canonical_json(manifest)
            _add_bytes(tar, MANIFEST_NAME, manifest_bytes)
            if signing_key is not None:
                _add_bytes(tar, SIGNATURE_NAME, canonical_json(signing_key.sign(manifest_bytes)))
            for path in sorted(model_files):
                _add_bytes(tar, path, model_files[path])
            _add_bytes(tar, REPORT_NAME, report_bytes)
        os.replace(tmp, out_path)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return manifest


def read_entries(path: Path) -> dict[str, bytes]:
    """Every file of the archive by name; anything but plain files with relative, non-escaping names
    is refused before it is read."""
    try:
        with tarfile.open(path, mode="r:") as tar:
            files: dict[str, bytes] = {}
            for member in tar.getmembers():
                if not member.isfile() or member.name.startswith("/") or ".." in member.name.split("/"):
                    raise BundleError("bundle holds an unexpected entry", entry=member.name)
                if member.name in files:
                    raise BundleError("bundle holds the same entry twice", entry=member.name)
                files[member.name] = tar.extractfile(member).read()
    except (tarfile.TarError, OSError) as e:
        raise BundleError(f"bundle archive unreadable: {e}", path=str(path)) from e
    if MANIFEST_NAME not in files:
        raise BundleError("bundle has no manifest.json", path=str(path))
    return files


def check_listed_files(manifest: dict[str, Any], files: dict[str, bytes]) -> None:
    """Every file the manifest lists is there with its length, then its sha256 (the length first: a
    truncated or padded file is named as such, and is refused before it is hashed)."""
    entries = dict(manifest.get("models", {}))
    entries["__report__"] = manifest.get("report", {})
    entries.update({f"file {path}": {"path": path, **meta} for path, meta in manifest.get("files", {}).items()})
    for name, entry in entries.items():
        data = files.get(entry.get("path", ""))
        if data is None:
            raise BundleError("file listed in the manifest is missing", entry=name, path=entry.get("path"))
        if len(data) != entry.get("length"):
            raise BundleError("file does not have its manifest length", entry=name, path=entry.get("path"),
                              expected=entry.get("length"), found=len(data))
        if sha256_bytes(data) != entry.get("sha256"):
            raise BundleError("file does not match its manifest hash", entry=name, path=entry.get("path"))


def read_verified_bundle(path: Path) -> tuple[dict[str, Any], dict[str, bytes]]:
    """Open an archive, check every listed file's length and sha256; returns (manifest, files). This
    checks integrity, not origin: a vehicle verifies the signature too (core.bundles.verify)."""
    files = read_entries(path)
    manifest = json.loads(files[MANIFEST_NAME])
    check_listed_files(manifest, files)
    return manifest, files
