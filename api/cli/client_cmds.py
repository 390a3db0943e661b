"""Client verbs: they speak HTTP to a Fleetcast server (FLEETCAST_URL, FLEETCAST_API_KEY)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import typer

from api.cli.client import ClientError, FleetcastClient
from api.cli.render import JobProgressDisplay, console, print_report, upload_progress
from api.cli.resumable_client import ResumableUploader, UploadOutcome, file_sha256
from storage.settings import get_settings

URL = typer.Option(None, "--url", envvar="FLEETCAST_URL", help="Server URL [default: http://127.0.0.1:8000]")
KEY = typer.Option(None, "--key", envvar="FLEETCAST_API_KEY",
                   help="API key [default: the local admin key of `fleetcast serve`]")


def client(url: str | None, key: str | None) -> FleetcastClient:
    if key is None:
        path = get_settings().bootstrap_admin_key_file
        key = path.read_text().strip() if path and path.exists() else None
    return FleetcastClient(url or os.environ.get("FLEETCAST_URL", "http://127.0.0.1:8000"), key)


def upload(
    area: str = typer.Argument(...), files: list[Path] = typer.Argument(..., exists=True, dir_okay=False),
    wait: bool = typer.Option(True, help="Wait until each log is validated"),
    via: str = typer.Option("auto", help="auto: straight to the bucket where the service stores on S3, else "
                            "resumable through the API (tus); direct, tus, or single (one request, no resume)"),
    part_mib: int = typer.Option(16, min=1, max=64, help="Part size of a resumable upload through the API, MiB"),
    parallel: int = typer.Option(4, min=1, max=16, help="Parts sent to the bucket at once (--via direct)"),
    obstacles_topic: str | None = typer.Option(None), url: str | None = URL, key: str | None = KEY,
) -> None:
    """Upload MCAP drive logs to an area. Resumable by default: run it again after an interruption and it
    continues where the service stopped receiving; failed requests are retried with backoff."""
    if via not in ("auto", "direct", "tus", "single"):
        raise typer.BadParameter("--via must be auto, direct, tus or single")
    c = client(url, key)
    ids = []
    with upload_progress() as progress:
        uploader = ResumableUploader(c, part_bytes=part_mib * 1024 * 1024, parallel_parts=parallel,
                                     on_retry=lambda msg: progress.console.print(f"[yellow]{msg}[/yellow]"))
        for f in files:
            size = f.stat().st_size
            if via == "single":
                task = progress.add_task(f.name, total=size)
                row = c.upload_log(area, f, on_progress=lambda sent, t=task: progress.update(t, completed=sent),
                                   obstacles=obstacles_topic)
                ids.append(row["id"])
                progress.console.print(f"uploaded {f.name}: log {row['id']} ({row['status']})")
                continue
            hashing = progress.add_task(f"sha256 {f.name}", total=size)
            sha = file_sha256(f, lambda done, t=hashing: progress.update(t, completed=done))
            progress.remove_task(hashing)
            task = progress.add_task(f.name, total=size)
            out = _resumable(uploader, via, area, f, sha, lambda sent, t=task: progress.update(t, completed=sent),
                             obstacles_topic)
            ids.append(out.log_id)
            resumed = f", resumed at {out.resumed_from} bytes" if out.resumed_from else ""
            progress.console.print(f"uploaded {f.name}: log {out.log_id} via {out.protocol}{resumed}, "
                                   f"{out.parts_sent} part(s) sent, {out.retries} retried request(s)")
    if wait:
        for row in c.wait_logs(area, ids):
            reason = f" — {row['reason']}" if row["reason"] else ""
            console.print(f"{row['filename']}: {row['status']}{reason}")


def _resumable(uploader: ResumableUploader, via: str, area: str, f: Path, sha: str, on_progress,  # noqa: ANN001
               obstacles_topic: str | None) -> UploadOutcome:
    if via in ("auto", "direct"):
        try:
            return uploader.direct(area, f, sha, on_progress, obstacles=obstacles_topic)
        except ClientError as e:
            if via == "direct" or e.where.get("error") != "direct_unavailable":
                raise
    return uploader.tus(area, f, sha, on_progress, obstacles=obstacles_topic)


def follow(c: FleetcastClient, job_id: str) -> dict:
    with JobProgressDisplay() as display:
        job = c.follow_job(job_id, display.update)
    colour = {"succeeded": "green", "failed": "red"}.get(job["state"], "yellow")
    reason = f" — {job['reason']}" if job["reason"] else ""
    console.print(f"job {job_id}: [{colour}]{job['state']}[/{colour}]{reason}")
    return job


def status(job_id: str = typer.Argument(...), url: str | None = URL, key: str | None = KEY) -> None:
    """Follow a job with a progress display until it ends."""
    if follow(client(url, key), job_id)["state"] != "succeeded":
        raise typer.Exit(1)


def pull(area: str = typer.Argument(...), out: Path = typer.Option(Path("."), help="Directory for the archive"),
         install: Path | None = typer.Option(None, help="Verify and install into this directory (a vehicle)"),
         pubkey: list[Path] = typer.Option([], help="Trusted public key PEM file(s); required with --install"),
         url: str | None = URL, key: str | None = KEY) -> None:
    """Download the area's latest bundle (hashes verified); with --install, verify its signature, expiry,
    area and version against the trusted keys and install it atomically."""
    from core.bundles.archive import read_verified_bundle

    c = client(url, key)
    if install is not None:
        from api.cli.install import install_latest
        from core.bundles.signing import TrustedKey, VerificationError

        if not pubkey:
            raise typer.BadParameter("--install needs at least one --pubkey", param_hint="--pubkey")
        trusted = [TrustedKey.from_pem(p.read_bytes()) for p in pubkey]
        try:
            done = install_latest(c, area, trusted, install)
        except VerificationError as e:
            console.print(f"[red]refused[/red]: {e.message} ({e.reason}); nothing was installed")
            raise typer.Exit(2) from e
        state = "installed" if done.changed else "already installed"
        console.print(f"bundle v{done.version} of {area} {state} at {done.path} (signature, expiry, area, version "
                      f"and every file's length and sha256 verified)")
        return
    meta = c.latest_bundle(area)
    out.mkdir(parents=True, exist_ok=True)
    path = c.download_bundle(meta["id"], out / f"{area}-v{meta['version']}.tar", meta["sha256"])
    manifest, _ = read_verified_bundle(path)
    console.print(f"bundle v{manifest['version']} of {area} → {path} (sha256 {meta['sha256'][:16]}…, "
                  f"{len(manifest['models'])} models, hashes verified)")


def new_signing_key(out: Path = typer.Argument(..., help="Where to write the private key (PEM)")) -> None:
    """Generate a bundle signing key for a deployment (docker-compose's `signing_key` secret)."""
    import os

    from core.bundles.signing import SigningKey

    key = SigningKey.generate()
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(out, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise typer.BadParameter(f"{out} exists; a signing key is never overwritten", param_hint="OUT") from None
    with os.fdopen(fd, "wb") as fh:
        fh.write(key.private_pem())
    console.print(f"signing key {key.key_id} written to {out} (owner-only); keep it secret and backed up")


def rotate_signing_key(old: Path = typer.Option(..., help="The current private key (PEM)"),
                       new: Path = typer.Option(..., help="The next private key (PEM), e.g. from new-signing-key"),
                       records: Path = typer.Option(
                           ..., help="Rotation records file (FLEETCAST_SIGNING_KEY_ROTATIONS_FILE)")) -> None:
    """Append a record, signed by the old key, that introduces the new one to vehicles; then point the
    service at the new key."""
    from core.bundles.signing import SigningKey

    old_key, new_key = SigningKey.from_pem(old.read_bytes()), SigningKey.from_pem(new.read_bytes())
    existing = json.loads(records.read_text()) if records.exists() else []
    existing.append(old_key.rotate_to(new_key))
    tmp = records.with_suffix(records.suffix + ".tmp")
    tmp.write_text(json.dumps(existing, indent=1))
    tmp.replace(records)
    console.print(f"rotation {old_key.key_id} → {new_key.key_id} appended to {records}; now set the service's "
                  "signing key to the new one (vehicles trusting the old key follow the record)")


def signing_keys(out: Path | None = typer.Option(None, help="Write the PEM here"),
                 url: str | None = URL, key: str | None = KEY) -> None:
    """Print the service's bundle-signing public key(s), to provision vehicles."""
    keys = client(url, key).get("/v1/signing-keys")
    for k in keys:
        console.print(f"key {k['key_id']} ({k['algorithm']}):\n{k['public_key_pem']}")
    if out is not None and keys:
        out.write_text(keys[0]["public_key_pem"])


def report(area: str = typer.Argument(...), as_json: bool = typer.Option(False, "--json"),
           url: str | None = URL, key: str | None = KEY) -> None:
    """Print the metric report of the area's latest bundle."""
    c = client(url, key)
    rep = c.report(c.latest_bundle(area)["id"])
    if as_json:
        print(json.dumps(rep, indent=2))
    else:
        print_report(rep)
