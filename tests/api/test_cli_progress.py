"""The CLI's upload progress: the bytes sent are reported up to the file's size, in chunks, and the
`upload` verb draws a bar per file while it streams."""

from __future__ import annotations

from fastapi.testclient import TestClient
from typer.testing import CliRunner

from api.cli import client_cmds
from api.cli.client import FleetcastClient
from api.cli.main import app
from tests.api.conftest import auth
from tests.support import straight_line_log


def _client(app_client: TestClient, key: str) -> FleetcastClient:
    c = FleetcastClient("http://testserver", key)
    c.http = TestClient(app_client.app, headers=auth(key))  # the same app, in-process, with this key
    return c


def test_upload_reports_bytes_sent_up_to_the_file_size(app_client, keys, areas, tmp_path):
    log = straight_line_log(tmp_path / "progress.mcap", n_tracks=12, seconds=40.0, road_test_id="rt-progress")
    seen: list[int] = []
    c = _client(app_client, keys["uploader"])
    row = c.upload_log("alpha", log, on_progress=seen.append, chunk_bytes=8 * 1024)
    c.wait_logs("alpha", [row["id"]])  # settled, so later tests see no log still being validated
    size = log.stat().st_size
    assert size > 3 * 8 * 1024 and len(seen) == -(-size // (8 * 1024))
    assert seen == sorted(seen) and seen[-1] == size


def test_the_upload_verb_draws_a_bar_per_file(app_client, keys, areas, tmp_path, monkeypatch):
    logs = [straight_line_log(tmp_path / f"bar-{i}.mcap", n_tracks=2 + i, seconds=12.0, road_test_id=f"rt-bar-{i}")
            for i in range(2)]
    monkeypatch.setattr(client_cmds, "client", lambda url, key: _client(app_client, keys["uploader"]))
    monkeypatch.setattr(client_cmds.console, "width", 120)
    result = CliRunner().invoke(app, ["upload", "alpha", *map(str, logs)])
    assert result.exit_code == 0, result.output
    for p in logs:
        assert f"uploaded {p.name}: log " in result.output and f"{p.name}: valid" in result.output
    assert "kB" in result.output  # the bar's byte count (rich's DownloadColumn)
