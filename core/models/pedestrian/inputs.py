"""Inputs of the pedestrian model, numpy only: training builds its tensors with this, and the onboard
runtime builds the ONNX inputs with the same function (no torch on the vehicle)."""

from __future__ import annotations

import numpy as np

from core.features.pedestrian import NO_NEIGHBOUR
from core.logs.contract import TYPE_CODES
from core.models.inputs import POSITION_SCALE_M

_TYPE_NAMES = [name for name, _ in sorted(TYPE_CODES.items(), key=lambda kv: kv[1])]
NEIGHBOUR_CHANNELS = ("rel_x", "rel_y", "valid", *(f"is_{name}" for name in _TYPE_NAMES))


def neighbour_inputs(pedestrian: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The `pedestrian` sub-key's columns → (neighbours (N, K, H, 7) float32 in NEIGHBOUR_CHANNELS, zero
    where invalid; neighbour_mask (N, K) float32, 1 where the slot holds somebody). Training and the
    onboard runtime build the ONNX inputs with this one function."""
    valid = pedestrian["neighbour_valid"]
    types = pedestrian["neighbour_type"].astype(np.int64)
    v = valid.astype(np.float32)[..., None]
    xy = pedestrian["neighbour_xy"].astype(np.float32) / POSITION_SCALE_M
    onehot = (types[..., None] == np.arange(len(_TYPE_NAMES))).astype(np.float32)
    onehot = np.broadcast_to(onehot[:, :, None, :], valid.shape + (len(_TYPE_NAMES),))
    out = np.concatenate([xy, v, onehot], axis=-1) * v
    mask = (valid.any(axis=-1) & (types != NO_NEIGHBOUR)).astype(np.float32)
    return np.ascontiguousarray(out), mask
