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


HIGHEST = ".highest-version"  # the highest version ever installed here: survives a deleted `current`
TRUSTED = "trusted-keys.json"  # keys learned from rotation records, and the ids they retired


def installed_version(install_dir: Path, area: str) -> int | None:
    """The version rollback is judged against: the highest ever installed here, not only what `current`
    says (deleting or editing `current` must not reopen older bundles)."""
    versions = []
    manifest = install_dir / CURRENT / "manifest.json"
    if manifest.exists():
        try:
            doc = json.loads(manifest.read_text())
        except ValueError as e:
            raise VerificationError(f"the installed manifest in {install_dir} is unreadable", reason="archive") from e
        if doc.get("area") != area:
            raise VerificationError(f"{install_dir} holds a bundle of area {doc.get('area')!r}, not {area!r}",
                                    reason="area")
        versions.append(int(doc["version"]))
    record = install_dir / HIGHEST
    if record.exists():
        versions.append(int(record.read_text().strip() or 0))
    return max(versions) if versions else None


def install_latest(c: FleetcastClient, area: str, trusted: list[TrustedKey], install_dir: Path,
                   now: datetime | None = None) -> Installed:
    now = now or datetime.now(UTC)
    install_dir.mkdir(parents=True, exist_ok=True)
    have = installed_version(install_dir, area)
    trusted = follow_rotations(c, trusted, install_dir)
    meta = c.latest_bundle(area)
    latest = verify_latest(meta.get("latest") or {}, trusted, area, None, now)
    if have is not None and latest["version"] == have and (install_dir / CURRENT).exists():
        return Installed(have, install_dir / CURRENT, changed=False)
    if have is not None and latest["version"] <= have:
        raise VerificationError(f"the server's latest is version {latest['version']}, not newer than the "
                                f"{have} installed here before: rollback refused", reason="rollback")
    download = install_dir / f".download-{uuid.uuid4().hex}.tar"
    try:
        try:
            c.download_bundle(meta["id"], download, latest["sha256"], area=area, max_bytes=latest.get("size_bytes"))
        except ClientError as e:
            if "sha256" in str(e) or "larger" in str(e):
                raise VerificationError(str(e), reason="sha256") from e
            raise
        _, files = verify_bundle(download, trusted, area, have, now, expected_sha256=latest["sha256"],
                                 expected_version=latest["version"])
        path = _publish(install_dir, latest["version"], files)
        _write_atomic(install_dir / HIGHEST, str(latest["version"]))
        return Installed(latest["version"], path, changed=True)
    finally:
        download.unlink(missing_ok=True)


def follow_rotations(c: FleetcastClient, trusted: list[TrustedKey],
                     install_dir: Path | None = None) -> list[TrustedKey]:
    """The keys to verify with now: the provisioned and previously learned ones, plus every key that the
    server's rotation records introduce through a chain starting at one of them, minus every key such a
    record retired (a rotated-out key, leaked or not, signs nothing more that this vehicle accepts).
    Learned keys are kept in `install_dir` so a vehicle does not depend on the server keeping records."""
    learned: dict = {"keys": [], "retired": []}
    store = install_dir / TRUSTED if install_dir is not None else None
    if store is not None and store.exists():
        learned = json.loads(store.read_text())
    keys = list(trusted) + [TrustedKey.from_pem(p) for p in learned["keys"]]
    retired = set(learned["retired"])
    try:
        pending = [r for r in c.get("/v1/signing-keys/rotations") if isinstance(r, dict)]
    except ClientError as e:
        if getattr(e, "where", {}).get("status") != 404:
            raise
        pending = []  # a server from before rotation records
    grew = True
    while grew:  # records may come in any order: repeat until no record adds a key
        grew = False
        for record in list(pending):
            try:
                new = accept_rotation(record, keys)
            except VerificationError:
                continue
            pending.remove(record)
            retired.add(record["signed_by"]["key_id"])
            if all(k.key_id != new.key_id for k in keys):
                keys.append(new)
                grew = True
    current = [k for k in keys if k.key_id not in retired]
    if store is not None:
        provisioned = {k.key_id for k in trusted}
        _write_atomic(store, json.dumps({"keys": [k.pem() for k in keys if k.key_id not in provisioned],
                                         "retired": sorted(retired)}))
    return current


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}")
    tmp.write_text(text)
    os.replace(tmp, path)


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
