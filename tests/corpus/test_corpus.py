"""Every input of the hostile corpus (tests/corpus/generate.py) is rejected with a message that names
the problem, read in a subprocess whose address space is capped at 3 GiB (tests/corpus/probe.py), so
memory is bounded by construction: an input that needed more would kill the probe and fail here. A
timeout guards against hangs; the measured times and peaks are in docs/benchmarks.md. The same inputs
through the API: tests/api/test_hostile_upload.py."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.corpus.generate import corpus, unicode_log

ROOT = Path(__file__).resolve().parents[2]
ENTRIES = {name: (kind, build, needle) for name, kind, build, needle in corpus()}
HANG_GUARD_S = 120


def probe(kind: str, path: Path) -> dict:
    done = subprocess.run([sys.executable, "-m", "tests.corpus.probe", kind, str(path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert done.returncode == 0, (path.name, done.returncode, done.stderr[-2000:])
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("name", sorted(ENTRIES))
def test_each_hostile_input_is_rejected_with_a_clear_message(name, tmp_path):
    kind, build, needle = ENTRIES[name]
    path = tmp_path / name
    path.write_bytes(build())
    got = probe(kind, path)
    assert got["outcome"] == "rejected", got
    assert needle.lower() in got["message"].lower(), got
    if kind == "log":
        assert str(path) in got["message"]  # it names the file


def test_ids_in_any_script_are_accepted(tmp_path):
    from core.logs.reader import read_log

    path = tmp_path / "unicode.mcap"
    path.write_bytes(unicode_log())
    log = read_log(path)
    assert {o.track_id for f in log.frames for o in f.obstacles} == {"车辆-७-🚗", "Ωmega"}

