import tarfile

import pytest

from core.bundles.archive import read_verified_bundle, write_bundle
from core.errors import BundleError


def _bundle(tmp_path):
    path = tmp_path / "b.tar"
    manifest = write_bundle(path, {"area": "x", "version": 3, "models": {"cv": {"path": "models/cv.json"}}},
                            {"models/cv.json": b'{"a": 1}'}, {"metrics": {}})
    return path, manifest


def test_manifest_lists_hashes_and_verifies(tmp_path):
    path, manifest = _bundle(tmp_path)
    assert manifest["models"]["cv"]["length"] == 8
    got, files = read_verified_bundle(path)
    assert got == manifest and files["models/cv.json"] == b'{"a": 1}'


def test_same_content_gives_the_same_archive_bytes(tmp_path):
    a, _ = _bundle(tmp_path)
    first = a.read_bytes()
    a2, _ = _bundle(tmp_path)
    assert a2.read_bytes() == first


def test_tampered_model_file_is_refused(tmp_path):
    path, _ = _bundle(tmp_path)
    with tarfile.open(path) as tar:
        members = {m.name: tar.extractfile(m).read() for m in tar.getmembers()}
    members["models/cv.json"] = b'{"a": 2}'
    import io

    with tarfile.open(path, "w") as tar:
        for name, data in members.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    with pytest.raises(BundleError, match="does not match its manifest hash"):
        read_verified_bundle(path)


def test_missing_model_file_is_refused_when_writing(tmp_path):
    with pytest.raises(BundleError, match="not in the bundle"):
        write_bundle(tmp_path / "c.tar", {"models": {"cv": {"path": "models/cv.json"}}}, {}, {})
