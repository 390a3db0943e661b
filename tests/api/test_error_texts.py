"""Errors never leak internals: a rejected log's reason names it by id, never by the server's storage
path; /readyz says which component is down, and only an admin key sees the error's text."""

from __future__ import annotations

import boto3
from botocore.config import Config

from storage.blobs_s3 import S3BlobStore
from storage.settings import get_settings
from tests.api.conftest import auth, wait_log


def test_a_rejected_logs_reason_names_it_by_id_not_by_path(app_client, keys, areas):
    r = app_client.post("/v1/areas/alpha/logs?filename=broken.mcap", headers=auth(keys["uploader"]),
                        content=b"this is not an MCAP file at all")
    assert r.status_code == 201, r.text
    row = wait_log(app_client, keys["uploader"], "alpha", r.json()["id"])
    assert row["status"] == "rejected"
    assert f"file=log {row['id']}" in row["reason"], row["reason"]
    home = str(get_settings().home_dir)
    assert home not in row["reason"] and "/storage/" not in row["reason"]


def test_readiness_names_the_component_and_keeps_its_error_for_admins(app_client, keys, tmp_path, monkeypatch):
    # A real S3 client against a closed port: the error text names the endpoint and the bucket.
    client = boto3.client("s3", endpoint_url="http://127.0.0.1:9", region_name="us-east-1",
                          aws_access_key_id="x", aws_secret_access_key="y",
                          config=Config(retries={"max_attempts": 1}, connect_timeout=1, read_timeout=1))
    store = S3BlobStore(client, "secret-bucket-name", tmp_path / "spool")
    monkeypatch.setattr("api.routers.health.get_blob_store", lambda: store)
    r = app_client.get("/readyz")
    assert r.status_code == 503
    assert r.json()["checks"] == {"database": "ok", "broker": "ok", "storage": "unreachable"}
    for key in (keys["uploader"], "fc_not_a_key"):
        assert app_client.get("/readyz", headers=auth(key)).json()["checks"]["storage"] == "unreachable"
    detail = app_client.get("/readyz", headers=auth(keys["admin"])).json()["checks"]["storage"]
    assert "127.0.0.1:9" in detail
