"""bench/autotune.py runs end to end on planted data with a small configuration and its figures hang
together: each method's evaluations are counted, the best ADE is the best any method found, and every
method's chosen θ is scored on the test split."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_autotune_bench_on_planted_data(tmp_path):
    out = tmp_path / "autotune.json"
    subprocess.run([sys.executable, str(ROOT / "bench" / "autotune.py"), "--drivers", "120", "--areas", "",
                    "--grid-step", "0.1", "--out", str(out)], check=True, cwd=ROOT, capture_output=True, timeout=600)
    result = json.loads(out.read_text())
    assert [r["theta_star"] for r in result["recovery"]] == ["comfort", "curves", "balanced"]
    assert all(0.0 <= r["cosine"] <= 1.0 for r in result["recovery"])
    (eff,) = result["efficiency"].values()
    methods = eff["methods"]
    assert methods["grid"]["evaluations"] == 66 == methods["tpe"]["evaluations"]  # 3 weights, step 0.1
    assert methods["siamese"]["evaluations"] == 3  # one per margin tried
    best = min(m["best_ade_m"] for m in methods.values())
    assert eff["best_ade_m"] == best
    for m in methods.values():
        assert 0.0 <= m["test_ade_m"] < 1.0 and abs(sum(m["theta"]) - 1.0) < 1e-2
        hit = m["evaluations_to_2pct"]
        assert hit is None or 1 <= hit <= m["evaluations"]
    # Whichever method found the best ADE reached it within its own evaluations.
    winner = min(methods.values(), key=lambda m: m["best_ade_m"])
    assert winner["evaluations_to_2pct"] is not None
