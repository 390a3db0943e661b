"""What a vehicle checks before it installs a bundle (docs/bundle-format.md, "Verification").

1. The signed "latest" document: its signature, that it has not expired (a replayed old "latest"
   cannot freeze a vehicle on an old bundle for longer than its lifetime, as TUF's timestamp role
   guards), its area, and that its version is newer than the installed one.
2. The archive: its sha256 equals the one the latest document names.
3. The manifest: its signature (manifest.sig) by a trusted key, its area, its expiry, its version (the
   latest document's, and newer than the installed one: no rollback).
4. Every listed file: its length, then its sha256; files the manifest does not list are refused.

Each refusal is a VerificationError whose `reason` names the check, so a vehicle (and its tests) can
tell a tampered archive from an expired one.
"""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from core.bundles.archive import (
    MANIFEST_NAME,
    REPORT_NAME,
    SIGNATURE_NAME,
    canonical_json,
    check_listed_files,
    read_entries,
    sha256_file,
)
from core.bundles.signing import SigningKey, TrustedKey, VerificationError, verify
from core.errors import BundleError


def signed_latest(key: SigningKey, area: str, version: int, sha256: str, now: datetime,
                  lifetime: timedelta, channel: str = "stable", size_bytes: int | None = None) -> dict[str, Any]:
    # `type` keeps a manifest from passing as a latest document (one key signs both); `channel` keeps a
    # replayed candidate answer from passing as the stable one; `size_bytes` bounds the download.
    doc = {"type": "latest", "channel": channel, "area": area, "version": version, "sha256": sha256,
           "size_bytes": size_bytes, "expires": (now + lifetime).isoformat()}
    return {"latest": doc, "signature": key.sign(canonical_json(doc))}


def _expiry(value: Any, what: str) -> datetime:
    try:
        expires = datetime.fromisoformat(str(value))
    except ValueError as e:
        raise VerificationError(f"the {what} has no valid expiry", reason="expired") from e
    return expires if expires.tzinfo else expires.replace(tzinfo=UTC)


def _check_common(doc: dict, what: str, area: str, installed_version: int | None, now: datetime) -> None:
    if doc.get("area") != area:
        raise VerificationError(f"the {what} is for area {doc.get('area')!r}, not {area!r}", reason="area")
    expires = _expiry(doc.get("expires"), what)
    if now >= expires:
        raise VerificationError(f"the {what} expired at {expires.isoformat()}", reason="expired")
    version = doc.get("version")
    if not isinstance(version, int):
        raise VerificationError(f"the {what} has no version", reason="version")
    if installed_version is not None and version <= installed_version:
        raise VerificationError(f"the {what} is version {version}, not newer than the installed "
                                f"{installed_version}: rollback refused", reason="rollback")


def verify_latest(doc: dict[str, Any], trusted: list[TrustedKey], area: str, installed_version: int | None,
                  now: datetime, channel: str = "stable") -> dict[str, Any]:
    latest = doc.get("latest") if isinstance(doc, dict) else None
    if not isinstance(latest, dict):
        raise VerificationError("the server sent no latest document", reason="unsigned")
    verify(canonical_json(latest), doc.get("signature"), trusted, "latest document")
    if latest.get("type") != "latest":
        raise VerificationError("the signed document is not a latest document", reason="version")
    if latest.get("channel") != channel:
        raise VerificationError(f"the latest document is for channel {latest.get('channel')!r}, not {channel!r}",
                                reason="channel")
    _check_common(latest, "latest document", area, installed_version, now)
    return latest


def verify_bundle(path: Path, trusted: list[TrustedKey], area: str, installed_version: int | None,
                  now: datetime, expected_sha256: str | None = None,
                  expected_version: int | None = None) -> tuple[dict[str, Any], dict[str, bytes]]:
    if expected_sha256 is not None and sha256_file(path) != expected_sha256:
        raise VerificationError("the archive does not match the sha256 the latest document names", reason="sha256")
    try:
        files = read_entries(path)
    except BundleError as e:
        raise VerificationError(str(e), reason="archive") from e
    manifest_bytes = files[MANIFEST_NAME]
    try:
        signature = json.loads(files[SIGNATURE_NAME]) if SIGNATURE_NAME in files else None
    except ValueError as e:
        raise VerificationError("manifest.sig is not JSON", reason="signature") from e
    verify(manifest_bytes, signature, trusted, "manifest")
    manifest = json.loads(manifest_bytes)
    _check_common(manifest, "manifest", area, installed_version, now)
    if expected_version is not None and manifest["version"] != expected_version:
        raise VerificationError(f"the manifest is version {manifest['version']}, the latest document says "
                                f"{expected_version}", reason="version")
    try:
        check_listed_files(manifest, files)
    except BundleError as e:
        reason = "length" if "length" in e.message else "sha256" if "hash" in e.message else "missing"
        raise VerificationError(e.message, reason=reason, **e.where) from e
    listed = ({e["path"] for e in manifest.get("models", {}).values()} | set(manifest.get("files", {}))
              | {REPORT_NAME, MANIFEST_NAME, SIGNATURE_NAME})
    extra = sorted(set(files) - listed)
    if extra:
        raise VerificationError("the archive holds files its manifest does not list", reason="unlisted",
                                files=",".join(extra[:5]))
    return manifest, files
