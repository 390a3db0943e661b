"""The onnxruntime session every exported graph runs in, made as the vehicle makes it; torch-free, so
the onboard runtime and the export parity checks share it."""

from __future__ import annotations

import numpy as np


def ort_session(graph: bytes, threads: int | None = None):  # noqa: ANN201 - onnxruntime.InferenceSession
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.log_severity_level = 3
    if threads:
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    # A bundle holds several sessions, each with its own thread pool; pools that spin-wait after a run
    # take the cores from the next model and from the numpy work between runs (bench/onboard.py).
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return ort.InferenceSession(graph, options, providers=["CPUExecutionProvider"])


def run_onnx(graph: bytes, inputs: dict[str, np.ndarray]) -> list[np.ndarray]:
    """Run an exported graph with onnxruntime on the CPU, in a session made as the vehicle makes it."""
    return ort_session(graph).run(None, inputs)
