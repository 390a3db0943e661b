"""The local blob store hands an upload's spool file over without copying it when both lie on one
filesystem, and copies it when they do not; either way the stored bytes are the file's."""

import os
import tempfile
from pathlib import Path

import pytest

from storage.blobs import LocalBlobStore


def test_a_consumed_file_on_the_same_filesystem_is_moved_into_place(tmp_path):
    store = LocalBlobStore(tmp_path / "store")
    src = tmp_path / "spool"
    src.write_bytes(b"log bytes" * 1000)
    inode = src.stat().st_ino
    store.put_file("logs/a/x.mcap", src, consume=True)
    stored = tmp_path / "store" / "logs" / "a" / "x.mcap"
    assert not src.exists() and stored.stat().st_ino == inode  # moved, not copied
    assert store.get_bytes("logs/a/x.mcap") == b"log bytes" * 1000


def test_a_consumed_file_on_another_filesystem_is_copied(tmp_path):
    shm = Path("/dev/shm")
    if not shm.is_dir() or os.stat(shm).st_dev == os.stat(tmp_path).st_dev:
        pytest.skip("needs /dev/shm on a filesystem of its own")
    store = LocalBlobStore(tmp_path / "store")
    fd, name = tempfile.mkstemp(dir=shm)
    os.write(fd, b"elsewhere")
    os.close(fd)
    try:
        store.put_file("logs/a/y.mcap", Path(name), consume=True)
        assert store.get_bytes("logs/a/y.mcap") == b"elsewhere"
        assert list((tmp_path / "store" / ".tmp").iterdir()) == []
    finally:
        Path(name).unlink(missing_ok=True)


def test_without_consume_the_source_stays(tmp_path):
    store = LocalBlobStore(tmp_path / "store")
    src = tmp_path / "kept"
    src.write_bytes(b"mine")
    store.put_file("k/v", src)
    assert src.read_bytes() == b"mine" and store.get_bytes("k/v") == b"mine"
