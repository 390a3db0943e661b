"""The blob store of the settings' backend (get_blob_store), and its local-directory implementation.
The interface and its errors are in storage/blob_store.py; the S3 one in storage/blobs_s3.py.

Writes are atomic: a writer fills a temporary file and publishes it only when the block exits cleanly,
so a reader never sees half an artifact and a crashed task leaves nothing behind under the real key.
"""

from __future__ import annotations

import errno
import os
import shutil
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from storage.blob_store import BlobNotFound, BlobStore, StorageError, check_key
from storage.temp_files import owned_tempfile, remove_orphans


class LocalBlobStore:
    def __init__(self, root: Path) -> None:
        self.root = Path(root).resolve()
        self.tmp = self.root / ".tmp"
        self.tmp.mkdir(parents=True, exist_ok=True)

    def _path(self, key: str) -> Path:
        return self.root / check_key(key)

    def exists(self, key: str) -> bool:
        return self._path(key).is_file()

    def size(self, key: str) -> int:
        try:
            return self._path(key).stat().st_size
        except FileNotFoundError as e:
            raise BlobNotFound("blob not found", key=key) from e

    @contextmanager
    def writer(self, key: str) -> Iterator[BinaryIO]:
        target = self._path(key)
        fd, tmp_name = owned_tempfile(self.tmp, "w-")
        try:
            with os.fdopen(fd, "wb") as fh:
                yield fh
                fh.flush()
                os.fsync(fh.fileno())
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp_name, target)
        except OSError as e:
            Path(tmp_name).unlink(missing_ok=True)
            raise StorageError(f"local storage write failed: {e.strerror or e}", key=key) from e
        except BaseException:
            Path(tmp_name).unlink(missing_ok=True)
            raise

    def put_file(self, key: str, path: Path, consume: bool = False) -> None:
        """Store a copy of the file. With `consume` the caller hands the file over: on the same
        filesystem it is moved into place (fsynced, then renamed) instead of copied, which halves the
        bytes written for an upload; across filesystems it is copied."""
        if consume:
            try:
                with open(path, "rb+") as fh:
                    os.fsync(fh.fileno())
                target = self._path(key)
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(path, target)
                return
            except OSError as e:
                if e.errno != errno.EXDEV:
                    raise StorageError(f"local storage write failed: {e.strerror or e}", key=key) from e
        with self.writer(key) as out, open(path, "rb") as src:
            shutil.copyfileobj(src, out, 1024 * 1024)

    def put_bytes(self, key: str, data: bytes) -> None:
        with self.writer(key) as out:
            out.write(data)

    def copy(self, source: str, key: str) -> None:
        try:
            with self.writer(key) as out, open(self._path(source), "rb") as src:
                shutil.copyfileobj(src, out, 1024 * 1024)
        except FileNotFoundError as e:
            raise BlobNotFound("blob not found", key=source) from e

    def get_bytes(self, key: str) -> bytes:
        try:
            return self._path(key).read_bytes()
        except FileNotFoundError as e:
            raise BlobNotFound("blob not found", key=key) from e

    def open_read(self, key: str) -> BinaryIO:
        try:
            return open(self._path(key), "rb")
        except FileNotFoundError as e:
            raise BlobNotFound("blob not found", key=key) from e

    @contextmanager
    def local_copy(self, key: str) -> Iterator[Path]:
        path = self._path(key)
        if not path.is_file():
            raise BlobNotFound("blob not found", key=key)
        yield path

    def delete(self, key: str) -> None:
        self._path(key).unlink(missing_ok=True)

    def list(self, prefix: str) -> list[str]:
        base = self.root / prefix if prefix else self.root
        if not base.exists():
            return []
        found = [p for p in base.rglob("*") if p.is_file() and self.tmp not in p.parents]
        return sorted(str(p.relative_to(self.root)) for p in found)

    def list_aged(self, prefix: str) -> list[tuple[str, float]]:
        """(key, seconds since it was last written) under `prefix`."""
        now = time.time()
        out = []
        for key in self.list(prefix):
            try:
                out.append((key, now - self._path(key).stat().st_mtime))
            except FileNotFoundError:
                continue  # removed since it was listed
        return out

    def ping(self) -> None:
        if not os.access(self.root, os.W_OK):
            raise StorageError("storage directory is not writable", path=str(self.root))

    def clean_temporaries(self, older_than_s: float = 3600.0) -> int:
        """Remove leftovers of writers that died mid-write; returns how many were removed. A live
        writer's file stays: its owner is named in it (storage/temp_files.py)."""
        return remove_orphans(self.tmp, ("w-",), older_than_s)


def blob_store_from_settings(settings) -> BlobStore:  # noqa: ANN001
    if settings.storage_backend == "local":
        return LocalBlobStore(settings.storage_dir)
    from storage.blobs_s3 import S3BlobStore

    return S3BlobStore(s3_client(settings), settings.s3_bucket, settings.home_dir / "spool")


def s3_client(settings, endpoint_url: str | None = None):  # noqa: ANN001, ANN201 - Settings, a boto3 client
    import boto3
    from botocore.config import Config

    return boto3.client(
        "s3",
        endpoint_url=endpoint_url or settings.s3_endpoint_url,
        region_name=settings.s3_region,
        aws_access_key_id=settings.s3_access_key_id,
        aws_secret_access_key=settings.s3_secret_access_key,
        config=Config(retries={"max_attempts": 5, "mode": "standard"}, connect_timeout=5, read_timeout=60,
                      signature_version="s3v4"),
    )


def direct_uploads(settings):  # noqa: ANN001, ANN201 - Settings → S3Multipart | None
    """Multipart uploads straight to the bucket, where the backend is S3; None on the local backend."""
    if settings.storage_backend != "s3":
        return None
    from storage.s3_multipart import S3Multipart

    client = s3_client(settings)
    public = settings.s3_public_endpoint_url
    return S3Multipart(client, s3_client(settings, public) if public else client, settings.s3_bucket)


_store_cache: dict[tuple, BlobStore] = {}


def get_blob_store() -> BlobStore:
    from storage.settings import get_settings

    s = get_settings()
    cache_key = (s.storage_backend, str(s.storage_dir), s.s3_endpoint_url, s.s3_bucket)
    if cache_key not in _store_cache:
        _store_cache[cache_key] = blob_store_from_settings(s)
    return _store_cache[cache_key]
