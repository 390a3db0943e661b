"""`fleetcast pull --install`: fetch the area's latest bundle and install it only after every check of
core.bundles.verify passes. Installation is atomic: files go into a new directory, which is renamed
into place, and then the `current` link is swapped in one rename. A vehicle reading `current` sees the
old bundle or the new one, never half of either."""

from __future__ import annotations

import json
import os
import shutil
import uuid
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from api.cli.client import ClientError, FleetcastClient
from core.bundles.signing import TrustedKey, VerificationError, accept_rotation
from core.bundles.verify import verify_bundle, verify_latest

CURRENT = "current"


@dataclass(frozen=True, slots=True)
class Installed:
    version: int
    path: Path
    changed: bool


def installed_version(install_dir: Path, area: str) -> int | None:
    manifest = install_dir / CURRENT / "manifest.json"
    if not manifest.exists():
        return None
    doc = json.loads(manifest.read_text())
    if doc.get("area") != area:
        raise VerificationError(f"{install_dir} holds a bundle of area {doc.get('area')!r}, not {area!r}",
                                reason="area")
    return int(doc["version"])


def install_latest(c: FleetcastClient, area: str, trusted: list[TrustedKey], install_dir: Path,
                   now: datetime | None = None) -> Installed:
    now = now or datetime.now(UTC)
    install_dir.mkdir(parents=True, exist_ok=True)
    have = installed_version(install_dir, area)
    trusted = follow_rotations(c, trusted)
    meta = c.latest_bundle(area)
    latest = verify_latest(meta.get("latest") or {}, trusted, area, None, now)
    if have is not None and latest["version"] == have:
        return Installed(have, install_dir / CURRENT, changed=False)
    if have is not None and latest["version"] < have:
        raise VerificationError(f"the server's latest is version {latest['version']}, older than the installed "
                                f"{have}: rollback refused", reason="rollback")
    download = install_dir / f".download-{uuid.uuid4().hex}.tar"
    try:
        try:
            c.download_bundle(meta["id"], download, latest["sha256"], area=area)
        except ClientError as e:
            if "sha256" in str(e):
                raise VerificationError("the archive does not match the sha256 the latest document names",
                                        reason="sha256") from e
            raise
        _, files = verify_bundle(download, trusted, area, have, now, expected_sha256=latest["sha256"],
                                 expected_version=latest["version"])
        return Installed(latest["version"], _publish(install_dir, latest["version"], files), changed=True)
    finally:
        download.unlink(missing_ok=True)


def follow_rotations(c: FleetcastClient, trusted: list[TrustedKey]) -> list[TrustedKey]:
    """The trusted keys plus every key the server's rotation records introduce through a chain that
    starts at a trusted key; records that no trusted key signed are ignored."""
    keys = list(trusted)
    pending = list(c.get("/v1/signing-keys/rotations"))
    grew = True
    while grew:  # records may come in any order: repeat until no record adds a key
        grew = False
        for record in list(pending):
            try:
                new = accept_rotation(record, keys)
            except VerificationError:
                continue
            pending.remove(record)
            if all(k.key_id != new.key_id for k in keys):
                keys.append(new)
                grew = True
    return keys


def _publish(install_dir: Path, version: int, files: dict[str, bytes]) -> Path:
    incoming = install_dir / f".incoming-{uuid.uuid4().hex}"
    for name, data in files.items():  # names were checked: relative, no "..", plain files
        target = incoming / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    final = install_dir / f"v{version}"
    if final.exists():  # left by an install that stopped before switching: it is not current
        shutil.rmtree(final)
    os.rename(incoming, final)
    link = install_dir / f".current-{uuid.uuid4().hex}"
    os.symlink(final.name, link)
    os.replace(link, install_dir / CURRENT)
    return install_dir / CURRENT
