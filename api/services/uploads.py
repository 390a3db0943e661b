"""Streaming log uploads: the body goes to a spool file chunk by chunk while its sha256 is computed;
nothing is recorded until the whole file is stored, so a dropped upload leaves no row behind."""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import AsyncIterator
from pathlib import Path

from fastapi.concurrency import run_in_threadpool

from api.errors import ApiError
from storage.blobs import remove_stale_files


def spool_dir(home: Path) -> Path:
    path = home / "spool" / "uploads"
    path.mkdir(parents=True, exist_ok=True)
    return path


def clean_spool(home: Path, older_than_s: float = 3600.0) -> int:
    """Remove partial uploads left by a process that died mid-upload (run at start-up). Only old ones:
    another API process sharing this home may be receiving an upload right now."""
    return remove_stale_files(spool_dir(home), older_than_s)


async def spool_upload(stream: AsyncIterator[bytes], home: Path, max_bytes: int) -> tuple[Path, str, int]:
    """Write the stream to a spool file; returns (path, sha256, size). Raises 413 past `max_bytes`."""
    fd, name = tempfile.mkstemp(dir=spool_dir(home), prefix="up-")
    path = Path(name)
    digest = hashlib.sha256()
    size = 0
    try:
        with os.fdopen(fd, "wb", buffering=0) as fh:
            async for chunk in stream:
                size += len(chunk)
                if size > max_bytes:
                    raise ApiError(413, "too_large", f"upload exceeds the maximum of {max_bytes} bytes")
                digest.update(chunk)
                await run_in_threadpool(fh.write, chunk)
        if size == 0:
            raise ApiError(400, "empty_body", "the request body must hold the MCAP log file")
    except BaseException:
        path.unlink(missing_ok=True)
        raise
    return path, digest.hexdigest(), size
