"""A vehicle pulls its area's bundle: the signing key is served, the latest answer carries a signed
short-lived document and the manifest's signature, `install_latest` installs atomically and only once
per version, refuses a bundle signed by a key the vehicle does not trust without touching what is
installed, and a vehicle key of one area cannot see another area's bundles."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient

from api.cli.client import FleetcastClient
from api.cli.install import install_latest
from core.bundles.signing import SigningKey, TrustedKey, VerificationError
from core.models.registry import BASELINES
from tests.api.conftest import auth, wait_job, wait_log
from tests.support import straight_line_log


def _bundle(app_client, key: str, area: str, tmp_path, tag: str) -> str:
    ids = []
    for i in range(2):
        path = straight_line_log(tmp_path / f"{tag}{i}.mcap", n_tracks=2 + i, seconds=12.0,
                                 road_test_id=f"rt-{tag}-{i}")
        r = app_client.post(f"/v1/areas/{area}/logs", headers=auth(key), content=path.read_bytes())
        assert wait_log(app_client, key, area, r.json()["id"])["status"] == "valid"
        ids.append(r.json()["id"])
    r = app_client.post(f"/v1/areas/{area}/jobs", headers=auth(key),
                        json={"log_ids": ids, "eval_log_ids": ids[1:], "models": list(BASELINES)})
    assert r.status_code == 202, r.text
    job = wait_job(app_client, key, r.json()["id"])
    assert job["state"] == "succeeded", job
    return job["bundle_id"]


@pytest.fixture(scope="module")
def bundles(app_client, keys, areas, tmp_path_factory):
    d = tmp_path_factory.mktemp("pull")
    return {"alpha": _bundle(app_client, keys["uploader"], "alpha", d, "pa"),
            "beta": _bundle(app_client, keys["other"], "beta", d, "pb")}


def _vehicle(key: str) -> FleetcastClient:
    from api.app import app

    c = FleetcastClient("http://testserver", None)
    c.http = TestClient(app, headers=auth(key))
    return c


def test_latest_carries_a_signed_document_and_the_manifest_signature(app_client, keys, bundles):
    h = auth(keys["vehicle"])
    (served,) = app_client.get("/v1/signing-keys", headers=h).json()
    trusted = TrustedKey.from_pem(served["public_key_pem"])
    assert trusted.key_id == served["key_id"]
    latest = app_client.get("/v1/areas/alpha/bundles/latest", headers=h).json()
    assert latest["latest"]["latest"]["area"] == "alpha" and latest["latest"]["latest"]["sha256"] == latest["sha256"]
    assert latest["manifest_signature"]["key_id"] == trusted.key_id
    assert "expires" in latest["manifest"] and latest["manifest"]["format_version"] == 2


def test_a_vehicle_installs_once_per_version_and_refuses_an_untrusted_signer(app_client, keys, bundles, tmp_path):
    (served,) = app_client.get("/v1/signing-keys", headers=auth(keys["vehicle"])).json()
    trusted = [TrustedKey.from_pem(served["public_key_pem"])]
    c = _vehicle(keys["vehicle"])
    first = install_latest(c, "alpha", trusted, tmp_path)
    assert first.changed and (tmp_path / "current").is_symlink()
    manifest = json.loads((tmp_path / "current" / "manifest.json").read_text())
    assert manifest["area"] == "alpha" and manifest["version"] == first.version
    assert all((tmp_path / "current" / e["path"]).exists() for e in manifest["models"].values())
    again = install_latest(c, "alpha", trusted, tmp_path)
    assert not again.changed and again.version == first.version

    other = tmp_path / "other"
    with pytest.raises(VerificationError) as e:
        install_latest(c, "alpha", [SigningKey.generate().trusted], other)
    assert e.value.reason == "untrusted_key"
    assert not (other / "current").exists() and not any(p.name.startswith("v") for p in other.iterdir())


def test_a_vehicle_key_cannot_read_another_areas_bundle(app_client, keys, bundles):
    h = auth(keys["vehicle"])  # scoped to alpha
    assert app_client.get("/v1/areas/beta/bundles/latest", headers=h).status_code == 404
    assert app_client.get(f"/v1/bundles/{bundles['beta']}/archive", headers=h).status_code == 404
    assert app_client.get(f"/v1/bundles/{bundles['beta']}/report", headers=h).status_code == 404
    own = app_client.get(f"/v1/bundles/{bundles['alpha']}/archive", headers=h)
    assert own.status_code == 200
    # The bundle exists: beta's own key reads it.
    assert app_client.get(f"/v1/bundles/{bundles['beta']}/report", headers=auth(keys["other"])).status_code == 200
    # Content-addressed fetch: in its own area by the archive's hash; another area's hash is not found.
    sha = app_client.get("/v1/areas/alpha/bundles/latest?channel=candidate", headers=h).json()["sha256"]
    by_hash = app_client.get(f"/v1/areas/alpha/bundles/by-sha256/{sha}", headers=h)
    assert by_hash.status_code == 200 and by_hash.headers["etag"] == f'"{sha}"'
    beta = app_client.get("/v1/areas/beta/bundles/latest?channel=candidate", headers=auth(keys["other"])).json()
    assert app_client.get(f"/v1/areas/alpha/bundles/by-sha256/{beta['sha256']}", headers=h).status_code == 404
    assert app_client.get(f"/v1/areas/beta/bundles/by-sha256/{beta['sha256']}", headers=h).status_code == 404
