"""Temporary files that name their owner, so that the leftovers of a killed process can be removed as
soon as it is gone instead of after an hour.

A name is `<prefix><host>.<pid>.<random>`. A file whose owner ran on this host and is no longer alive is
an orphan; a file from another host (a directory shared over the network) is judged by its age only,
since its owner's pid means nothing here.
"""

from __future__ import annotations

import os
import socket
import tempfile
import time
from pathlib import Path

_HOST = socket.gethostname().replace(".", "_")[:64]


def owned_tempfile(directory: Path, prefix: str) -> tuple[int, str]:
    """mkstemp in `directory` with the owner in the name; returns (fd, path) as mkstemp does."""
    directory.mkdir(parents=True, exist_ok=True)
    return tempfile.mkstemp(dir=directory, prefix=f"{prefix}{_HOST}.{os.getpid()}.")


def _owner(name: str, prefix: str) -> tuple[str, int] | None:
    if not name.startswith(prefix):
        return None
    parts = name[len(prefix):].split(".")
    if len(parts) < 3 or not parts[1].isdigit():
        return None
    return parts[0], int(parts[1])


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    return True


def is_orphan(path: Path, prefixes: tuple[str, ...], older_than_s: float, now: float | None = None) -> bool:
    for prefix in prefixes:
        owner = _owner(path.name, prefix)
        if owner is not None and owner[0] == _HOST:
            return owner[1] != os.getpid() and not _alive(owner[1])
    return path.stat().st_mtime < (now or time.time()) - older_than_s


def remove_orphans(directory: Path, prefixes: tuple[str, ...], older_than_s: float = 3600.0) -> int:
    """Remove the files in `directory` whose owner died (this host) or that are older than
    `older_than_s` (any host, or names without an owner); returns how many were removed."""
    if not directory.is_dir():
        return 0
    now = time.time()
    removed = 0
    for p in directory.iterdir():
        try:
            if p.is_file() and is_orphan(p, prefixes, older_than_s, now):
                p.unlink()
                removed += 1
        except FileNotFoundError:
            continue  # its writer finished or cleaned it up meanwhile
    return removed


def upload_spool_dir(home: Path) -> Path:
    """Where the API spools uploads while they stream in (api/services/uploads.py)."""
    path = home / "spool" / "uploads"
    path.mkdir(parents=True, exist_ok=True)
    return path


def clean_upload_spool(home: Path, older_than_s: float = 3600.0) -> int:
    """Remove partial uploads left by an API process that died mid-upload (run at start-up and by the
    reaper). An upload another live API process is receiving stays: its owner is in its name."""
    return remove_orphans(upload_spool_dir(home), ("up-",), older_than_s)
