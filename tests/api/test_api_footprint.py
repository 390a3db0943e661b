"""The API process enqueues stage tasks by name and never loads the stage code: PyTorch and
onnxruntime stay out of it (about 550 MiB of resident memory per API process)."""

import subprocess
import sys


def test_importing_the_api_loads_neither_torch_nor_the_stage_code():
    probe = ("import sys, api.app, api.cli.server; "
             "print(sorted(m for m in ('torch', 'onnxruntime', 'workers.tasks', 'workers.model_stages') "
             "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
