"""The semantic-map raster of one target at one frame: crop the static layer, draw the agents.

`render_raster` is the only rasterizer: training (core.features) and the onboard runtime both call it,
with a static layer either freshly rendered or loaded from its bytes, which give identical pixels.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from core.raster.agents import AgentsAtTime
from core.raster.config import RasterConfig
from core.raster.drawing import SHIFT
from core.raster.errors import RasterError
from core.raster.static_layer import StaticLayer
from core.raster.transforms import opencv_matrix, raster_from_world


@dataclass(frozen=True, slots=True, eq=False)
class Raster:
    image: np.ndarray  # (output_px, output_px, 3) uint8 BGR
    # World metres -> continuous pixel (column, row) of `image` (core.raster.transforms conventions).
    # The one matrix a model uses to put predictions into, or read them out of, the raster.
    world_to_raster: np.ndarray


def render_raster(static: StaticLayer, agents: AgentsAtTime, target_index: int, config: RasterConfig) -> Raster:
    """Heading-up raster around agent `target_index` at its current (last) history sample."""
    if static.config_digest != _static_digest(config):
        raise RasterError("static layer was drawn with another raster config; re-render or fetch its key",
                          layer=static.config_digest[:12], config=_static_digest(config)[:12])
    if agents.history_steps != config.history_steps or abs(agents.step_s - config.step_s) > 1e-9:
        raise RasterError("agents were sampled with another history than the config's",
                          agents_steps=agents.history_steps, config_steps=config.history_steps)
    if not 0 <= target_index < len(agents.track_ids):
        raise RasterError("target index out of range", target_index=target_index, agents=len(agents.track_ids))
    if not agents.valid[target_index, -1]:
        raise RasterError("target has no position at the current time", track_id=agents.track_ids[target_index])
    world_to_raster = raster_from_world(agents.xy[target_index, -1], float(agents.heading[target_index, -1]), config)
    image = crop_static_layer(static, world_to_raster, config)
    draw_agents(image, agents, target_index, world_to_raster, config)
    return Raster(image=image, world_to_raster=world_to_raster)


def crop_static_layer(static: StaticLayer, world_to_raster: np.ndarray, config: RasterConfig) -> np.ndarray:
    """One bilinear affine warp from the layer; pixels off the layer are black."""
    out = config.output_px
    if config.resample == "direct":
        size, to_warp = out, world_to_raster
    else:
        size = config.crop_px
        to_warp = np.diag([size / out, size / out, 1.0]) @ world_to_raster
    warp_from_layer = opencv_matrix(to_warp) @ np.linalg.inv(opencv_matrix(static.world_to_layer))
    image = cv2.warpAffine(static.image, warp_from_layer[:2], (size, size), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))
    if size != out:
        image = cv2.resize(image, (out, out), interpolation=cv2.INTER_AREA)
    return image


def history_brightness(config: RasterConfig) -> np.ndarray:
    """(H,) colour scale of each history sample, oldest first: linear in age, reaching black one step
    past the oldest sample. Black itself is never drawn: a black box would look like off-road and would
    erase the map under the trail."""
    ages_s = np.arange(config.history_steps - 1, -1, -1) * config.step_s
    return 1.0 - ages_s / (config.history_s + config.step_s)


def draw_agents(
    image: np.ndarray, agents: AgentsAtTime, target_index: int | None, world_to_raster: np.ndarray,
    config: RasterConfig,
) -> None:
    """Rotated boxes, oldest sample first so newer ones cover older ones; at each sample the other agents
    (yellow) first, then the target (red). Agents outside the image are dropped before any box is built."""
    n, steps = agents.valid.shape
    if n == 0:
        return
    m = opencv_matrix(world_to_raster)
    x, y = agents.xy[..., 0], agents.xy[..., 1]
    cu = m[0, 0] * x + m[0, 1] * y + m[0, 2]  # (A, H) box centres in pixels
    cv = m[1, 0] * x + m[1, 1] * y + m[1, 2]
    reach = (np.hypot(agents.length, agents.width) / 2.0 * (config.output_px / config.extent_m) + 1.0)[:, None]
    size = image.shape[0]
    with np.errstate(invalid="ignore"):
        # The bounding circle meets the image; what lies outside is clipped by OpenCV.
        drawn = agents.valid & (cu + reach >= 0) & (cu - reach <= size) & (cv + reach >= 0) & (cv - reach <= size)
    keep = np.flatnonzero(drawn.any(axis=1))
    if not len(keep):
        return
    drawn = drawn[keep]
    u, v = _box_pixels(agents, keep, cu[keep], cv[keep], m)
    # Clipping keeps a stray far-away sample of a kept agent inside int32 once scaled.
    fixed = np.rint(np.clip(np.stack([u, v], axis=-1), -1.0e6, 1.0e6) * (1 << SHIFT)).astype(np.int32)
    # A box identical to the same agent's next one is covered by it entirely (a stopped car): skip it.
    # Each corner's two int32 coordinates are compared as one int64.
    packed = fixed.view(np.int64)[..., 0]  # (K, H, 4)
    drawn[:, :-1] &= ~(drawn[:, 1:] & np.all(packed[:, :-1] == packed[:, 1:], axis=2))
    target = -1 if target_index is None else int(np.searchsorted(keep, target_index))
    if target >= len(keep) or keep[target] != target_index:
        target = -1  # the target itself is off the image (only possible for a caller's own matrix)
    others = drawn.copy()
    if target >= 0:
        others[target] = False
    near = _boxes_meet(u, v, others)
    yellow, red = _step_colours(config)
    for k in range(steps):
        batch = np.flatnonzero(others[:, k])
        if len(batch):
            cv2.fillPoly(image, fixed[batch, k], yellow[k], cv2.LINE_8, SHIFT)
            # One fillPoly call fills where its polygons overlap even-odd, as holes. Drawing each box
            # that may overlap another (their pixel bounding boxes meet) once more on its own fills them.
            for a in batch[near[batch, k]]:
                cv2.fillConvexPoly(image, fixed[a, k], yellow[k], cv2.LINE_8, SHIFT)
        if target >= 0 and drawn[target, k]:
            cv2.fillConvexPoly(image, fixed[target, k], red[k], cv2.LINE_8, SHIFT)


def _box_pixels(
    agents: AgentsAtTime, keep: np.ndarray, cu: np.ndarray, cv: np.ndarray, m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Corner pixel coordinates u, v (K, H, 4) of the kept agents' boxes around centres cu, cv (K, H).

    Written out element-wise: numpy's stacked matmul over thousands of 2 x 2 products costs more than
    the drawing."""
    half_l, half_w = (agents.length[keep] / 2.0)[:, None, None], (agents.width[keep] / 2.0)[:, None, None]
    # Front-left, front-right, rear-right, rear-left in the agent's frame: a convex ring.
    along = half_l * np.array([1.0, 1.0, -1.0, -1.0])
    left = half_w * np.array([1.0, -1.0, -1.0, 1.0])
    heading = agents.heading[keep]
    c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
    dx, dy = along * c - left * s, along * s + left * c
    u = cu[..., None] + m[0, 0] * dx + m[0, 1] * dy
    v = cv[..., None] + m[1, 0] * dx + m[1, 1] * dy
    return u, v


def _boxes_meet(u: np.ndarray, v: np.ndarray, drawn: np.ndarray) -> np.ndarray:
    """(A, H): the box's axis-aligned pixel bounds meet those of another box drawn at the same sample.
    A superset of the boxes that overlap; in a heading-up crop cars in neighbouring lanes mostly stay
    apart, which bounding circles would not."""
    n = len(drawn)
    if n < 2:
        return np.zeros(drawn.shape, dtype=bool)
    # Element-wise over the four corners: faster than a reduction along a length-4 axis.
    u0 = np.minimum(np.minimum(u[..., 0], u[..., 1]), np.minimum(u[..., 2], u[..., 3]))
    u1 = np.maximum(np.maximum(u[..., 0], u[..., 1]), np.maximum(u[..., 2], u[..., 3]))
    v0 = np.minimum(np.minimum(v[..., 0], v[..., 1]), np.minimum(v[..., 2], v[..., 3]))
    v1 = np.maximum(np.maximum(v[..., 0], v[..., 1]), np.maximum(v[..., 2], v[..., 3]))
    meet = ((u0[:, None] <= u1[None]) & (u0[None] <= u1[:, None]) & (v0[:, None] <= v1[None])
            & (v0[None] <= v1[:, None]) & drawn[:, None] & drawn[None])  # (A, A, H)
    meet[np.arange(n), np.arange(n)] = False
    return meet.any(axis=1)


@lru_cache(maxsize=32)
def _step_colours(config: RasterConfig) -> tuple[list[tuple[int, ...]], list[tuple[int, ...]]]:
    scale = history_brightness(config)
    return ([tuple(round(c * f) for c in config.agent_bgr) for f in scale],
            [tuple(round(c * f) for c in config.target_bgr) for f in scale])


@lru_cache(maxsize=32)
def _static_digest(config: RasterConfig) -> str:
    # Hashing the config per sample would cost as much as drawing an agent.
    return config.static_digest()
