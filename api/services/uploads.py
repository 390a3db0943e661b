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

# Chunks arrive at up to 256 KiB; hashing and writing them a batch at a time costs one threadpool
# hop per batch instead of one per chunk, and keeps the event loop free for other requests.
BATCH_BYTES = 4 * 1024 * 1024


async def spool_upload(stream: AsyncIterator[bytes], home: Path, max_bytes: int) -> tuple[Path, str, int]:
    """Write the stream to a spool file; returns (path, sha256, size). Raises 413 past `max_bytes`.
    At most one batch (BATCH_BYTES plus a chunk) is held in memory."""
    fd, name = owned_tempfile(upload_spool_dir(home), "up-")
    path = Path(name)
    digest = hashlib.sha256()
    size = 0
    batch: list[bytes] = []
    pending = 0
    try:
        with os.fdopen(fd, "wb", buffering=0) as fh:
            async for chunk in stream:
                size += len(chunk)
                if size > max_bytes:
                    raise ApiError(413, "too_large", f"upload exceeds the maximum of {max_bytes} bytes")
                batch.append(chunk)
                pending += len(chunk)
                if pending >= BATCH_BYTES:
                    await run_in_threadpool(_write_batch, fh, digest, batch)
                    batch, pending = [], 0
            if batch:
                await run_in_threadpool(_write_batch, fh, digest, batch)
        if size == 0:
            raise ApiError(400, "empty_body", "the request body must hold the MCAP log file")
    except BaseException:
        path.unlink(missing_ok=True)
        raise
    return path, digest.hexdigest(), size


def _write_batch(fh, digest, chunks: list[bytes]) -> None:  # noqa: ANN001 - a raw file, a hashlib object
    for chunk in chunks:
        digest.update(chunk)  # hashlib releases the GIL for large buffers
    fh.writelines(chunks)
