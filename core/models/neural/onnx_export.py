"""ONNX export of the learned models (opset 17) and the input/output signature a bundle records.

The TorchScript-based exporter is used (dynamo=False): it handles nn.LSTM / LSTMCell and the fixed
decoder unroll directly, and the batch dimension stays dynamic.
"""

from __future__ import annotations

import io
import warnings
from typing import Any

import torch

from core.models.inputs import HISTORY_CHANNELS

OPSET = 17


def export_module(module: torch.nn.Module, example: tuple[torch.Tensor, ...], input_names: list[str],
                  output_names: list[str], first_axes: dict[str, str] | None = None) -> bytes:
    """The module as ONNX bytes. Every input's and output's first axis is dynamic, named "batch" unless
    `first_axes` names it otherwise (an input whose length is not the batch's)."""
    module.eval()
    buf = io.BytesIO()
    axes = {n: {0: (first_axes or {}).get(n, "batch")} for n in input_names + output_names}
    with warnings.catch_warnings():
        # The exporter warns about LSTM batch sizes and its own deprecation; parity tests check the result.
        warnings.simplefilter("ignore")
        torch.onnx.export(module, example, buf, input_names=input_names, output_names=output_names,
                          opset_version=OPSET, dynamic_axes=axes, dynamo=False, do_constant_folding=True)
    return buf.getvalue()


def trajectory_example(model: Any, batch: int = 2) -> tuple[torch.Tensor, ...]:
    h = model.params.get("history_steps", 20)
    g = torch.Generator().manual_seed(0)
    history = torch.rand(batch, h, len(HISTORY_CHANNELS), generator=g)
    if not model.uses_map:
        return (history,)
    px = model.config.raster_px
    return history, torch.rand(batch, 3, px, px, generator=g)


def trajectory_signature(model: Any) -> dict[str, Any]:
    h = model.params.get("history_steps", 20)
    inputs = [{"name": "history", "dtype": "float32", "shape": ["batch", h, len(HISTORY_CHANNELS)],
               "channels": list(HISTORY_CHANNELS), "built_by": "core.models.inputs.history_inputs"}]
    if model.uses_map:
        px = model.config.raster_px
        inputs.append({"name": "raster", "dtype": "float32", "shape": ["batch", 3, px, px], "layout": "NCHW BGR [0,1]",
                       "built_by": "core.raster.render_raster + core.models.inputs.raster_inputs"})
    channels = ["x", "y", "sigma_x", "sigma_y", "rho"] if model.uncertainty else ["x", "y"]
    outputs = [{"name": "trajectory", "dtype": "float32", "shape": ["batch", model.config.steps, len(channels)],
                "channels": channels, "frame": "obstacle (x forward, y left), metres",
                "step_s": model.config.step_s}]
    return {"inputs": inputs, "outputs": outputs, "opset": OPSET}


def export_trajectory(model: Any) -> bytes:
    names = ["history", "raster"] if model.uses_map else ["history"]
    return export_module(model.net, trajectory_example(model), names, ["trajectory"])
