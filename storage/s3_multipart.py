"""S3 multipart uploads for direct-to-bucket ingest: the API creates the upload and presigns one URL per
part; the client sends the parts to the bucket itself and the bucket assembles the object. Every client
error becomes a StorageError naming the operation and key."""

from __future__ import annotations

from dataclasses import dataclass

from storage.blob_store import StorageError, check_key

# S3's own limits: parts of 5 MiB to 5 GiB, the last one smaller; at most 10,000 per upload.
MIN_PART_BYTES = 5 * 1024 * 1024
MAX_PARTS = 10_000


@dataclass(frozen=True)
class StoredPart:
    number: int
    size: int
    etag: str


class S3Multipart:
    def __init__(self, client, presign_client, bucket: str) -> None:  # noqa: ANN001 - boto3 clients
        # Presigned URLs name the endpoint they were signed for: the one clients reach, which behind a
        # proxy or in compose differs from the one the service uses (Settings.s3_public_endpoint_url).
        self.client, self.presign_client, self.bucket = client, presign_client, bucket

    def _call(self, what: str, key: str, fn, **kw):  # noqa: ANN001, ANN202 - a boto3 method
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            return fn(Bucket=self.bucket, Key=check_key(key), **kw)
        except (ClientError, BotoCoreError) as e:
            raise StorageError(f"S3 {what} failed: {e}", key=key, bucket=self.bucket) from e

    def create(self, key: str) -> str:
        return self._call("create multipart upload", key, self.client.create_multipart_upload)["UploadId"]

    def presign_part(self, key: str, upload_id: str, number: int, expires_s: int) -> str:
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            return self.presign_client.generate_presigned_url(
                "upload_part", ExpiresIn=expires_s,
                Params={"Bucket": self.bucket, "Key": check_key(key), "UploadId": upload_id, "PartNumber": number})
        except (ClientError, BotoCoreError) as e:
            raise StorageError(f"S3 presign failed: {e}", key=key, bucket=self.bucket) from e

    def parts(self, key: str, upload_id: str) -> list[StoredPart]:
        out: list[StoredPart] = []
        marker = 0
        while True:
            page = self._call("list parts", key, self.client.list_parts, UploadId=upload_id, PartNumberMarker=marker)
            out += [StoredPart(int(p["PartNumber"]), int(p["Size"]), p["ETag"]) for p in page.get("Parts", [])]
            if not page.get("IsTruncated"):
                return out
            marker = int(page["NextPartNumberMarker"])

    def complete(self, key: str, upload_id: str, parts: list[StoredPart]) -> None:
        body = {"Parts": [{"PartNumber": p.number, "ETag": p.etag} for p in parts]}
        self._call("complete multipart upload", key, self.client.complete_multipart_upload, UploadId=upload_id,
                   MultipartUpload=body)

    def abort(self, key: str, upload_id: str) -> None:
        self._call("abort multipart upload", key, self.client.abort_multipart_upload, UploadId=upload_id)
