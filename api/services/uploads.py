"""Streaming log uploads: the body goes to a spool file chunk by chunk while its sha256 is computed;
nothing is recorded until the whole file is stored, so a dropped upload leaves no row behind."""

from __future__ import annotations

import hashlib
import os
from collections.abc import AsyncIterator
from pathlib import Path

from fastapi.concurrency import run_in_threadpool

from api.errors import ApiError
from storage.temp_files import owned_tempfile, upload_spool_dir


async def spool_upload(stream: AsyncIterator[bytes], home: Path, max_bytes: int) -> tuple[Path, str, int]:
    """Write the stream to a spool file; returns (path, sha256, size). Raises 413 past `max_bytes`."""
    fd, name = owned_tempfile(upload_spool_dir(home), "up-")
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
