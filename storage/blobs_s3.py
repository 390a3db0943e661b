"""The S3-compatible blob store. S3 publishes an object only when its upload completes, so a writer
spools to a local file (named by its owner, storage/temp_files.py) and uploads it on a clean exit.
Every client error becomes a StorageError naming the operation, key and bucket."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from storage.blob_store import StorageError, check_key
from storage.temp_files import owned_tempfile, remove_orphans

COPY_OBJECT_MAX_BYTES = 5 * 1024**3


class S3BlobStore:
    def __init__(self, client, bucket: str, spool_dir: Path) -> None:  # noqa: ANN001 - boto3 client
        self.client = client
        self.bucket = bucket
        self.spool_dir = Path(spool_dir)
        self.spool_dir.mkdir(parents=True, exist_ok=True)

    def _fail(self, what: str, key: str, e: Exception) -> StorageError:
        return StorageError(f"S3 {what} failed: {e}", key=key, bucket=self.bucket)

    def exists(self, key: str) -> bool:
        from botocore.exceptions import ClientError

        try:
            self.client.head_object(Bucket=self.bucket, Key=check_key(key))
            return True
        except ClientError as e:
            if e.response.get("Error", {}).get("Code") in ("404", "NoSuchKey", "NotFound"):
                return False
            raise self._fail("head", key, e) from e

    def size(self, key: str) -> int:
        from botocore.exceptions import ClientError

        try:
            return int(self.client.head_object(Bucket=self.bucket, Key=check_key(key))["ContentLength"])
        except ClientError as e:
            raise self._fail("head", key, e) from e

    @contextmanager
    def writer(self, key: str) -> Iterator[BinaryIO]:
        # S3 publishes an object only when its upload completes, so spooling then uploading is atomic.
        check_key(key)
        fd, tmp_name = owned_tempfile(self.spool_dir, "s3w-")
        try:
            with os.fdopen(fd, "wb") as fh:
                yield fh
            self._upload(key, Path(tmp_name))
        finally:
            Path(tmp_name).unlink(missing_ok=True)

    def _upload(self, key: str, path: Path) -> None:
        from boto3.exceptions import S3UploadFailedError
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            self.client.upload_file(str(path), self.bucket, key)
        except (ClientError, BotoCoreError, S3UploadFailedError) as e:  # the transfer manager wraps 5xx
            raise self._fail("upload", key, e) from e

    def put_file(self, key: str, path: Path, consume: bool = False) -> None:  # noqa: ARG002 - S3 always copies
        self._upload(check_key(key), Path(path))

    def put_bytes(self, key: str, data: bytes) -> None:
        with self.writer(key) as out:
            out.write(data)

    def copy(self, source: str, key: str) -> None:
        """Inside the bucket: no byte comes through this host. One CopyObject up to S3's 5 GiB limit (the
        managed copy would split even a small object into 8 MiB part copies); multipart copy above it."""
        from boto3.exceptions import S3UploadFailedError
        from boto3.s3.transfer import TransferConfig
        from botocore.exceptions import BotoCoreError, ClientError

        src = {"Bucket": self.bucket, "Key": check_key(source)}
        try:
            if self.size(source) <= COPY_OBJECT_MAX_BYTES:
                self.client.copy_object(CopySource=src, Bucket=self.bucket, Key=check_key(key))
            else:
                self.client.copy(src, self.bucket, check_key(key),
                                 Config=TransferConfig(multipart_chunksize=512 * 1024**2))
        except (ClientError, BotoCoreError, S3UploadFailedError) as e:
            raise self._fail("copy", key, e) from e

    def get_bytes(self, key: str) -> bytes:
        with self.open_read(key) as fh:
            return fh.read()

    def open_read(self, key: str) -> BinaryIO:
        from botocore.exceptions import ClientError

        try:
            return self.client.get_object(Bucket=self.bucket, Key=check_key(key))["Body"]
        except ClientError as e:
            raise self._fail("get", key, e) from e

    @contextmanager
    def local_copy(self, key: str) -> Iterator[Path]:
        from botocore.exceptions import BotoCoreError, ClientError

        fd, tmp_name = owned_tempfile(self.spool_dir, "s3r-")
        os.close(fd)
        try:
            try:
                self.client.download_file(self.bucket, check_key(key), tmp_name)
            except (ClientError, BotoCoreError) as e:
                raise self._fail("download", key, e) from e
            yield Path(tmp_name)
        finally:
            Path(tmp_name).unlink(missing_ok=True)

    def delete(self, key: str) -> None:
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            self.client.delete_object(Bucket=self.bucket, Key=check_key(key))
        except (ClientError, BotoCoreError) as e:
            raise self._fail("delete", key, e) from e

    def list(self, prefix: str) -> list[str]:
        from botocore.exceptions import BotoCoreError, ClientError

        keys: list[str] = []
        try:
            for page in self.client.get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=prefix):
                keys.extend(obj["Key"] for obj in page.get("Contents", []))
        except (ClientError, BotoCoreError) as e:
            raise self._fail("list", prefix, e) from e
        return sorted(keys)

    def list_aged(self, prefix: str) -> list[tuple[str, float]]:
        """(key, seconds since it was last written) under `prefix`."""
        from datetime import UTC, datetime

        from botocore.exceptions import BotoCoreError, ClientError

        now = datetime.now(UTC)
        out: list[tuple[str, float]] = []
        try:
            for page in self.client.get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=prefix):
                out += [(o["Key"], (now - o["LastModified"]).total_seconds()) for o in page.get("Contents", [])]
        except (ClientError, BotoCoreError) as e:
            raise self._fail("list", prefix, e) from e
        return out

    def clean_temporaries(self, older_than_s: float = 3600.0) -> int:
        """Remove the spool files of uploads and downloads whose process died."""
        return remove_orphans(self.spool_dir, ("s3w-", "s3r-"), older_than_s)

    def ping(self) -> None:
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            self.client.head_bucket(Bucket=self.bucket)
        except (ClientError, BotoCoreError) as e:
            raise StorageError(f"S3 bucket unreachable: {e}", bucket=self.bucket) from e
