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
from core.raster.drawing import SHIFT, fixed_point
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
    (yellow) first, then the target (red). Samples outside the image are skipped before drawing."""
    n, steps = agents.valid.shape
    if n == 0:
        return
    corners_m = _box_corners(agents)  # (A, H, 4, 2)
    m = opencv_matrix(world_to_raster)
    uv = corners_m @ m[:2, :2].T + m[:2, 2]
    size = image.shape[0]
    lo, hi = uv.min(axis=2), uv.max(axis=2)
    visible = (agents.valid & np.all(np.isfinite(uv), axis=(2, 3))
               & np.all(hi >= -1.0, axis=2) & np.all(lo <= size, axis=2))
    if not visible.any():
        return
    is_other = np.ones(n, dtype=bool)
    if target_index is not None:
        is_other[target_index] = False
    others = visible & is_other[:, None]
    overlapping = _overlapping(uv, others)
    fixed = fixed_point(corners_m, m)
    scale = history_brightness(config)
    for k in range(steps):
        colour = tuple(round(c * scale[k]) for c in config.agent_bgr)
        batch = others[:, k] & ~overlapping[:, k]
        if batch.any():
            # One call for all agents of this sample; overlapping boxes are left out of it because one
            # fillPoly fills overlaps even-odd (as holes).
            cv2.fillPoly(image, fixed[batch, k], colour, cv2.LINE_8, SHIFT)
        for a in np.flatnonzero(others[:, k] & overlapping[:, k]):
            cv2.fillConvexPoly(image, fixed[a, k], colour, cv2.LINE_8, SHIFT)
        if target_index is not None and visible[target_index, k]:
            red = tuple(round(c * scale[k]) for c in config.target_bgr)
            cv2.fillConvexPoly(image, fixed[target_index, k], red, cv2.LINE_8, SHIFT)


def _box_corners(agents: AgentsAtTime) -> np.ndarray:
    half_l, half_w = agents.length / 2.0, agents.width / 2.0
    # Front-left, front-right, rear-right, rear-left in the agent's frame: a convex ring.
    along = np.stack([half_l, half_l, -half_l, -half_l], axis=1)[:, None, :]  # (A, 1, 4)
    left = np.stack([half_w, -half_w, -half_w, half_w], axis=1)[:, None, :]
    c, s = np.cos(agents.heading)[..., None], np.sin(agents.heading)[..., None]  # (A, H, 1)
    x = agents.xy[..., 0:1] + along * c - left * s
    y = agents.xy[..., 1:2] + along * s + left * c
    return np.stack([x, y], axis=-1)


def _overlapping(uv: np.ndarray, drawn: np.ndarray) -> np.ndarray:
    """(A, H): the box overlaps (or touches) another drawn box of the same sample. Bounding circles
    first, then the separating-axis test on the few pairs whose circles meet."""
    n, steps = drawn.shape
    out = np.zeros((n, steps), dtype=bool)
    if n < 2:
        return out
    centre = uv.mean(axis=2)  # (A, H, 2)
    radius = np.linalg.norm(uv - centre[:, :, None, :], axis=3).max(axis=2)  # (A, H)
    dist = np.linalg.norm(centre[:, None] - centre[None, :], axis=3)  # (A, A, H)
    meet = (dist <= radius[:, None] + radius[None, :]) & drawn[:, None] & drawn[None, :]
    i, j, k = np.nonzero(np.triu(np.ones((n, n), dtype=bool), 1)[:, :, None] & meet)
    if len(i) == 0:
        return out
    p, q = uv[i, k], uv[j, k]  # (P, 4, 2)
    edges = np.concatenate([p[:, 1:3] - p[:, 0:2], q[:, 1:3] - q[:, 0:2]], axis=1)  # (P, 4, 2)
    axes = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    proj_p = np.einsum("pac,pkc->pak", axes, p)
    proj_q = np.einsum("pac,pkc->pak", axes, q)
    separated = (proj_p.max(axis=2) < proj_q.min(axis=2)) | (proj_q.max(axis=2) < proj_p.min(axis=2))
    hit = ~separated.any(axis=1)
    out[i[hit], k[hit]] = True
    out[j[hit], k[hit]] = True
    return out


@lru_cache(maxsize=32)
def _static_digest(config: RasterConfig) -> str:
    # Hashing the config per sample would cost as much as drawing an agent.
    return config.static_digest()
