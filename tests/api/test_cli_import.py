"""`fleetcast import eth-ucy`: files in, one log per scene out, and bad input named on one line."""

from __future__ import annotations

from typer.testing import CliRunner

from api.cli.main import app
from core.logs.contract import Topics
from core.logs.reader import read_log


def test_import_eth_ucy_writes_one_readable_log_per_scene(tmp_path):
    src = tmp_path / "toy.txt"
    src.write_text("".join(f"{f * 10} 1 {0.5 * f:.2f} 0.0\n{f * 10} 2 0.0 {0.4 * f:.2f}\n" for f in range(12)))
    result = CliRunner().invoke(app, ["import", "eth-ucy", str(src), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert "toy:" in result.output and "2 pedestrians" in result.output
    log = read_log(tmp_path / "out" / "toy.mcap", Topics())
    assert len(log.frames) > 40  # 11 annotated intervals of 0.4 s resampled at 0.1 s


def test_import_eth_ucy_names_the_bad_line(tmp_path):
    src = tmp_path / "bad.txt"
    src.write_text("0 1 0.0 0.0\n10 1 zero 0.0\n")
    result = CliRunner().invoke(app, ["import", "eth-ucy", str(src), "--out", str(tmp_path / "out")])
    assert result.exit_code != 0
    assert "line=2" in str(result.exception) or "line 2" in str(result.exception), result.exception
    assert not (tmp_path / "out" / "bad.mcap").exists()
