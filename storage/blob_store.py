"""What every blob store offers (a local directory, an S3-compatible bucket) and the errors it raises."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO, Protocol

from core.errors import FleetcastError


class StorageError(FleetcastError):
    """The blob store failed (disk full, S3 error); `where` names the key and backend."""

    kind = "storage_error"


class BlobNotFound(StorageError):
    """A key that should exist does not: lost data, never worth retrying."""

    kind = "blob_not_found"


def check_key(key: str) -> str:
    # Keys are built by the service from ids and hashes; refuse anything that could escape the root.
    parts = key.split("/")
    if not key or key.startswith("/") or any(p in ("", ".", "..") for p in parts) or "\\" in key:
        raise StorageError("invalid blob key", key=key)
    return key


class BlobStore(Protocol):
    def exists(self, key: str) -> bool: ...
    def size(self, key: str) -> int: ...
    def put_file(self, key: str, path: Path, consume: bool = False) -> None: ...
    def put_bytes(self, key: str, data: bytes) -> None: ...
    def copy(self, source: str, key: str) -> None: ...
    def get_bytes(self, key: str) -> bytes: ...
    def delete(self, key: str) -> None: ...
    def list(self, prefix: str) -> list[str]: ...
    def ping(self) -> None: ...
    def open_read(self, key: str) -> BinaryIO: ...
    def local_copy(self, key: str) -> Iterator[Path]: ...
    def writer(self, key: str) -> Iterator[BinaryIO]: ...
    def clean_temporaries(self, older_than_s: float = 3600.0) -> int: ...
