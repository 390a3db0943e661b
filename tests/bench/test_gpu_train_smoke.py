"""bench/gpu_train.py runs end to end on the CPU with a tiny configuration and reports its figures."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_gpu_train_runs_on_cpu_with_a_tiny_config(tmp_path):
    out = tmp_path / "figures.json"
    subprocess.run([sys.executable, str(ROOT / "bench" / "gpu_train.py"), "--steps", "3", "--warmup", "1",
                    "--batch", "4", "--px", "64", "--width-mult", "0.25", "--device", "cpu", "--workers", "1",
                    "--logs", "1", "--duration-s", "20", "--json", str(out)], check=True, cwd=ROOT,
                   capture_output=True, timeout=600)
    figures = json.loads(out.read_text())
    assert figures["steps_timed"] == 2 and figures["batch"] == 4 and figures["px"] == 64
    assert figures["train_samples_per_s"] > 0 and figures["loader_samples_per_s"] > 0
    assert figures["bf16"] is False and figures["peak_gpu_memory_gib"] is None  # CPU: fp32, no GPU memory
    assert figures["dataset_samples"] > 100 and figures["final_loss"] > 0


def test_gpu_train_measures_the_scene_model_too(tmp_path):
    out = tmp_path / "figures.json"
    subprocess.run([sys.executable, str(ROOT / "bench" / "gpu_train.py"), "--model", "scene", "--steps", "3",
                    "--warmup", "1", "--batch", "8", "--device", "cpu", "--workers", "0", "--logs", "1",
                    "--duration-s", "20", "--json", str(out)], check=True, cwd=ROOT, capture_output=True, timeout=600)
    figures = json.loads(out.read_text())
    assert figures["model"] == "scene" and figures["px"] is None and figures["steps_timed"] == 2
    assert figures["train_samples_per_s"] > 0 and figures["final_loss"] > 0
