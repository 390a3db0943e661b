"""Where an upload's body is written: on low-priority threads of their own, never on the threads that
serve status reads; and the API freezes its start-up objects out of the garbage collector's scans."""

from __future__ import annotations

import asyncio
import gc
import os
import sys
import threading

import pytest
from fastapi.testclient import TestClient

from api.services import uploads
from storage.temp_files import upload_spool_dir


@pytest.mark.skipif(sys.platform != "linux", reason="per-thread nice values are Linux's")
def test_spool_writers_run_below_the_process_priority() -> None:
    def probe() -> tuple[str, int]:
        return threading.current_thread().name, os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    name, nice = uploads._writers.submit(probe).result()
    assert name.startswith("fleetcast-spool")
    assert nice == max(uploads.SPOOL_NICE, os.getpriority(os.PRIO_PROCESS, 0))
    # The calling thread (like the threads that serve status reads) keeps its priority.
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) < nice


def test_a_cancelled_upload_waits_for_its_batch_before_the_file_closes(tmp_path) -> None:  # noqa: ANN001
    started, release = threading.Event(), threading.Event()
    written: list[int] = []
    real = uploads._write_batch

    def slow_batch(fh, digest, chunks):  # noqa: ANN001, ANN202
        started.set()
        release.wait(10)
        real(fh, digest, chunks)
        written.append(sum(map(len, chunks)))

    async def body():  # noqa: ANN202
        yield b"x" * (uploads.BATCH_BYTES + 1)
        await asyncio.sleep(3600)

    async def main() -> None:
        task = asyncio.create_task(uploads.spool_upload(body(), tmp_path, 10 * uploads.BATCH_BYTES))
        await asyncio.to_thread(started.wait, 10)
        task.cancel()
        await asyncio.sleep(0.05)
        assert not task.done()  # still waiting for the writer, which holds the file
        release.set()
        with pytest.raises(asyncio.CancelledError):
            await task

    uploads._write_batch = slow_batch
    try:
        asyncio.run(main())
    finally:
        uploads._write_batch = real
    assert written == [uploads.BATCH_BYTES + 1]  # the batch went to the file, then the file was removed
    assert list(upload_spool_dir(tmp_path).iterdir()) == []


def test_the_api_freezes_its_start_up_objects(test_home) -> None:  # noqa: ANN001
    from api.app import create_app

    gc.unfreeze()  # another test's app may have frozen them already
    assert gc.get_freeze_count() == 0
    with TestClient(create_app()) as client:
        assert client.get("/healthz").status_code == 200
        assert gc.get_freeze_count() > 0
