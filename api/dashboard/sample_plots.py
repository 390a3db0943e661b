"""One sample prediction drawn over its semantic-map raster (core/pipeline/samples.py): the history,
the ground-truth future, each model's predicted trajectory with 1σ and 2σ ellipses of its covariance
every second, a multi-modal model's other modes thinner and faded by probability with the probability
at each mode's end, and the generator's top-k trajectories, faded by probability.

Everything is drawn in the raster's pixel frame, through the sample's own world -> raster matrix and
the rasterizer's point transform (core.raster.transforms), so a trajectory lands on the pixels the model
saw. A covariance C in metres becomes J C Jᵀ in pixels, J the matrix's linear part."""

from __future__ import annotations

import base64
import io
import math
from typing import Any

import cv2
import numpy as np
from matplotlib import patheffects
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse

from api.dashboard.plots import DRAW_LOCK, PALETTE, model_colours
from core.raster.transforms import world_to_raster_points

TRUTH, HISTORY, GENERATED = "#39ff5a", "#ffffff", "#ff3df5"
ELLIPSE_EVERY_S = 1.0
# The raster is dimmed under the drawing: its lane colours (hue = lane heading) would drown the lines.
RASTER_BRIGHTNESS = 0.55
OUTLINE = [patheffects.withStroke(linewidth=4.0, foreground="black")]
THIN_OUTLINE = [patheffects.withStroke(linewidth=3.0, foreground="black")]


def sample_png(sample: dict[str, Any], step_s: float, raster_px: int, model_names: list[str]) -> bytes:
    matrix = np.asarray(sample["world_to_raster"], dtype=np.float64)
    colours = model_colours(model_names)
    with DRAW_LOCK:
        fig = Figure(figsize=(4.0, 4.0), dpi=100, layout="constrained")
        ax = fig.subplots()
        _background(ax, sample.get("raster_png"), raster_px)
        # The truth first and widest: predictions along it stay visible on top of it.
        truth = _uv(matrix, sample["future_xy"])
        ax.plot(truth[:, 0], truth[:, 1], color=TRUTH, lw=3.0, label="ground truth", path_effects=OUTLINE)
        for name, pred in sorted(sample["predictions"].items()):
            uv, colour = _uv(matrix, pred["xy"]), colours.get(name, PALETTE[0])
            ax.plot(uv[:, 0], uv[:, 1], color=colour, lw=1.6, label=name, path_effects=THIN_OUTLINE)
            if pred.get("cov") is not None:
                _ellipses(ax, matrix, pred["xy"], pred["cov"], step_s, colour)
            if pred.get("modes"):
                _modes(ax, matrix, pred["modes"], pred["probabilities"], colour, raster_px)
        # Dashed and on top: a generated trajectory often runs along a model's line.
        for i, gen in enumerate(sample.get("generated") or []):
            uv = _uv(matrix, gen["xy"])
            ax.plot(uv[:, 0], uv[:, 1], color=GENERATED, lw=1.3, ls="--", alpha=0.5 + 0.5 * gen["probability"],
                    label="generated top-k" if i == 0 else None)
        hist = _uv(matrix, sample["history_xy"])
        ax.plot(hist[:, 0], hist[:, 1], color=HISTORY, lw=2.0, marker=".", ms=3, label="history")
        ax.set_xlim(0, raster_px)
        ax.set_ylim(raster_px, 0)  # image rows grow downwards
        ax.set_xticks([])
        ax.set_yticks([])
        ax.legend(loc="lower left", fontsize=6.5, framealpha=0.75)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", metadata={"Software": None})
        return buf.getvalue()


def _modes(ax, matrix: np.ndarray, modes: list, probabilities: list, colour: str,  # noqa: ANN001 - an Axes
           px: int) -> None:
    """Every mode (the first, most probable, is the model's line already drawn): thin, its opacity its
    probability, labelled with the probability where it ends inside the view."""
    top = max(probabilities) or 1.0
    for k, (mode, p) in enumerate(zip(modes, probabilities, strict=True)):
        uv = _uv(matrix, mode)
        if k:
            ax.plot(uv[:, 0], uv[:, 1], color=colour, lw=1.0, alpha=0.25 + 0.75 * p / top, path_effects=THIN_OUTLINE)
        end = uv[-1]
        if 0 <= end[0] < px and 0 <= end[1] < px:
            ax.text(end[0], end[1], f"{p:.2f}", color=colour, fontsize=6, ha="left", va="bottom",
                    path_effects=THIN_OUTLINE)


def _uv(matrix: np.ndarray, xy: list) -> np.ndarray:
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return world_to_raster_points(matrix, pts)


def _background(ax, raster_png: str | None, px: int) -> None:  # noqa: ANN001 - a matplotlib Axes
    if raster_png is None:
        ax.set_facecolor("#202020")  # no map: the same frame, on plain ground
        ax.text(px / 2, px * 0.04, "no map: no raster", color="#bbbbbb", ha="center", va="top", fontsize=7)
        return
    bgr = cv2.imdecode(np.frombuffer(base64.b64decode(raster_png), np.uint8), cv2.IMREAD_COLOR)
    rgb = (bgr[..., ::-1] * RASTER_BRIGHTNESS).astype(np.uint8)
    ax.imshow(rgb, extent=(0, rgb.shape[1], rgb.shape[0], 0), interpolation="nearest")


def _ellipses(ax, matrix: np.ndarray, xy: list, cov: list, step_s: float, colour: str) -> None:  # noqa: ANN001
    every = max(1, int(round(ELLIPSE_EVERY_S / step_s)))
    centres = _uv(matrix, xy)
    jac = matrix[:2, :2]
    for t in range(every - 1, len(cov), every):
        c = jac @ np.asarray(cov[t], dtype=np.float64) @ jac.T
        values, vectors = np.linalg.eigh((c + c.T) / 2)
        values = np.clip(values, 0.0, None)
        angle = math.degrees(math.atan2(vectors[1, 1], vectors[0, 1]))
        for k, alpha in ((1.0, 0.8), (2.0, 0.35)):
            ax.add_patch(Ellipse(tuple(centres[t]), 2 * k * math.sqrt(values[1]), 2 * k * math.sqrt(values[0]),
                                 angle=angle, fill=False, ec=colour, lw=1.0, alpha=alpha))
