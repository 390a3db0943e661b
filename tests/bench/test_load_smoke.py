"""bench/load.py runs end to end on the embedded service in a tiny configuration, and its correctness
outputs hold: every upload was accepted, listed and stored with the sha256 of the body the client sent
(recomputed here from the seed, independently of the bench), the pollers got answers, and every figure
the issue asks for is reported. Timings are never asserted."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def _body_sha256(seed: int, size: int, chunk: int = 1024 * 1024) -> str:
    # The bench's body: numpy's default generator seeded with `seed`, drawn chunk by chunk.
    rng, digest, left = np.random.default_rng(seed), hashlib.sha256(), size
    while left > 0:
        digest.update(rng.bytes(min(chunk, left)))
        left -= chunk
    return digest.hexdigest()


def test_load_bench_tiny_embedded(tmp_path):
    out = tmp_path / "load.json"
    proc = subprocess.run([sys.executable, str(ROOT / "bench" / "load.py"), "--backend", "embedded", "--seconds", "2",
                           "--pollers", "3", "--uploads", "2", "--upload-mb", "3", "--tmp", str(tmp_path),
                           "--json", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads(out.read_text())

    upload, checks = result["upload"], result["checks"]
    records = upload["records"]
    assert len(records) >= 2 and {r["uploader"] for r in records} == {0, 1}
    assert checks["ok"] and checks["problems"] == [] and checks["verified"] == len(records) == upload["succeeded"]
    for r in records:
        assert r["status"] == 201 and r["bytes"] == 3_000_000 and r["log_id"]
        assert r["client_sha256"] == r["server_sha256"] == _body_sha256(r["seed"], r["bytes"])
    assert len({r["seed"] for r in records}) == len(records)
    assert sum(checks["log_statuses"].values()) == len(records)
    assert result["targets"]["all_uploads_present_with_sha256"] is True

    poll = result["poll"]
    assert poll["requests"] > 0 and poll["failures"] == 0
    assert 0 < poll["p50_ms"] <= poll["p99_ms"] <= poll["max_ms"]
    assert upload["bytes"] == 3_000_000 * len(records) and upload["throughput_mb_s"] > 0
    memory = result["memory"]
    assert memory["api_peak_rss_mib"] >= memory["api_rss_before_mib"] > 0
    assert all(math.isfinite(v) for v in (poll["p99_ms"], upload["throughput_mb_s"], memory["api_peak_rss_mib"]))
    assert set(result["targets"]) == {"poll_p99_under_100ms", "upload_at_least_100mb_s", "api_rss_bounded",
                                      "all_uploads_present_with_sha256"}
