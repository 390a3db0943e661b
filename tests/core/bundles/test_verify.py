"""Every refusal of bundle verification, each on its own doctored archive or document: tampered
files, a tampered manifest, expiry, another area, rollback, untrusted and unsigned, unlisted files,
a stale or forged "latest" document, and key rotation."""

from __future__ import annotations

import io
import json
import tarfile
from datetime import UTC, datetime, timedelta

import pytest

from core.bundles.archive import canonical_json, write_bundle
from core.bundles.signing import SigningKey, VerificationError, accept_rotation
from core.bundles.verify import signed_latest, verify_bundle, verify_latest

NOW = datetime(2026, 12, 12, 12, 0, tzinfo=UTC)
KEY = SigningKey.generate()
TRUST = [KEY.trusted]
ONNX = b"\x08\x07graph-bytes" * 50


def _write(tmp_path, name="b.tar", area="alpha", version=3, expires=NOW + timedelta(days=30), key=KEY):
    path = tmp_path / name
    manifest = {"area": area, "version": version, "expires": expires.isoformat(),
                "models": {"lstm": {"path": "models/lstm.json", "artifacts": {"model.onnx": "models/lstm/model.onnx"}}}}
    write_bundle(path, manifest, {"models/lstm.json": b'{"m": 1}', "models/lstm/model.onnx": ONNX},
                 {"metrics": {}}, signing_key=key)
    return path


def _rewrite(src, dst, change):
    """Copy a tar, passing each (name, bytes) through `change` (return None to drop, a list to add)."""
    out = io.BytesIO()
    with tarfile.open(src) as tin, tarfile.open(fileobj=out, mode="w") as tout:
        entries = [(m.name, tin.extractfile(m).read()) for m in tin.getmembers()]
        for name, data in change(entries):
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tout.addfile(info, io.BytesIO(data))
    dst.write_bytes(out.getvalue())
    return dst


def _refused(reason, path, **kw):
    args = {"trusted": TRUST, "area": "alpha", "installed_version": 2, "now": NOW, **kw}
    with pytest.raises(VerificationError) as e:
        verify_bundle(path, **args)
    assert e.value.reason == reason, e.value
    return e.value


def test_a_signed_bundle_verifies_and_lists_every_file(tmp_path):
    manifest, files = verify_bundle(_write(tmp_path), TRUST, "alpha", 2, NOW)
    assert manifest["version"] == 3 and files["models/lstm/model.onnx"] == ONNX
    assert manifest["files"]["models/lstm/model.onnx"]["length"] == len(ONNX)


def test_a_flipped_byte_in_a_model_file_is_refused_by_its_hash(tmp_path):
    src = _write(tmp_path)

    def flip(entries):
        return [(n, d[:-1] + bytes([d[-1] ^ 1]) if n.endswith(".onnx") else d) for n, d in entries]

    err = _refused("sha256", _rewrite(src, tmp_path / "t.tar", flip))
    assert "model.onnx" in str(err)


def test_a_truncated_model_file_is_refused_by_its_length(tmp_path):
    src = _write(tmp_path)
    cut = _rewrite(src, tmp_path / "t.tar", lambda es: [(n, d[:-10] if n.endswith(".onnx") else d) for n, d in es])
    _refused("length", cut)


def test_a_tampered_manifest_is_refused_by_its_signature(tmp_path):
    src = _write(tmp_path)

    def bump(entries):
        out = []
        for n, d in entries:
            if n == "manifest.json":
                doc = json.loads(d)
                doc["version"] = 99  # an attacker's "newer" bundle
                d = canonical_json(doc)
            out.append((n, d))
        return out

    _refused("signature", _rewrite(src, tmp_path / "t.tar", bump))


def test_an_expired_manifest_is_refused(tmp_path):
    _refused("expired", _write(tmp_path, expires=NOW - timedelta(seconds=1)))


def test_another_areas_bundle_is_refused(tmp_path):
    _refused("area", _write(tmp_path, area="beta"))


@pytest.mark.parametrize("version", [1, 2])
def test_an_older_or_the_installed_version_is_refused_as_rollback(tmp_path, version):
    _refused("rollback", _write(tmp_path, version=version))


def test_a_bundle_signed_by_an_untrusted_key_is_refused(tmp_path):
    _refused("untrusted_key", _write(tmp_path, key=SigningKey.generate()))


def test_an_unsigned_bundle_is_refused(tmp_path):
    src = _write(tmp_path)
    _refused("unsigned", _rewrite(src, tmp_path / "t.tar", lambda es: [(n, d) for n, d in es if n != "manifest.sig"]))


def test_a_file_the_manifest_does_not_list_is_refused(tmp_path):
    src = _write(tmp_path)
    _refused("unlisted", _rewrite(src, tmp_path / "t.tar", lambda es: [*es, ("models/evil.so", b"x")]))


def test_an_archive_other_than_the_one_the_latest_document_names_is_refused(tmp_path):
    _refused("sha256", _write(tmp_path), expected_sha256="0" * 64)


def _latest(**kw):
    args = {"area": "alpha", "version": 3, "sha256": "ab" * 32, "now": NOW, "lifetime": timedelta(hours=1), **kw}
    return signed_latest(KEY, **args)


def test_a_fresh_latest_document_verifies():
    assert verify_latest(_latest(), TRUST, "alpha", 2, NOW)["version"] == 3


@pytest.mark.parametrize(("doc", "reason"), [
    (lambda: _latest(now=NOW - timedelta(hours=2)), "expired"),  # a replayed old answer: freeze attack
    (lambda: _latest(area="beta"), "area"),
    (lambda: _latest(version=2), "rollback"),
    (lambda: {**_latest(), "latest": {**_latest()["latest"], "version": 7}}, "signature"),
    (lambda: {"latest": _latest()["latest"]}, "unsigned"),
    (lambda: _latest(channel="candidate"), "channel"),  # a replayed candidate answer
    (lambda: {**_latest(), "signature": "junk"}, "signature"),
])
def test_a_stale_forged_or_foreign_latest_document_is_refused(doc, reason):
    with pytest.raises(VerificationError) as e:
        verify_latest(doc(), TRUST, "alpha", 2, NOW)
    assert e.value.reason == reason


def test_a_rotation_record_signed_by_the_old_key_introduces_the_new_one(tmp_path):
    new = SigningKey.generate()
    record = KEY.rotate_to(new)
    trusted = [*TRUST, accept_rotation(record, TRUST)]
    verify_bundle(_write(tmp_path, key=new), trusted, "alpha", 2, NOW)
    forged = SigningKey.generate().rotate_to(SigningKey.generate())
    with pytest.raises(VerificationError) as e:
        accept_rotation(forged, TRUST)
    assert e.value.reason == "untrusted_key"
