"""The API process enqueues stage tasks by name and validates job configs without the models'
networks, so PyTorch, onnxruntime and the stage code stay out of it (about 700 MiB of resident
memory per API process)."""

import subprocess
import sys


def test_the_api_loads_neither_torch_nor_the_stage_code_even_validating_a_job():
    probe = ("import sys, api.app, api.cli.server; from core.pipeline.config import job_config; "
             "job_config(None, {'models': {'semantic_lstm': {'raster_px': 64}, 'pedestrian': {'heads': 4}}}); "
             "print(sorted(m for m in ('torch', 'onnxruntime', 'workers.tasks', 'workers.model_stages') "
             "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
