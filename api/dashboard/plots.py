"""Report plots, drawn on the server with matplotlib's Agg canvas (no display, no pyplot state): ADE and
FDE against the prediction horizon, one line per trajectory model.

Output is deterministic (fixed SVG ids, no date), so one bundle's plot is always the same bytes.
Matplotlib is not thread-safe and requests are served from a thread pool, hence the lock."""

from __future__ import annotations

import io
import threading
from typing import Any

import matplotlib

matplotlib.use("Agg")

from matplotlib.figure import Figure  # noqa: E402 - after choosing the backend

DRAW_LOCK = threading.Lock()
# Text stays text in the SVG (searchable, and drawn in the page's font) instead of glyph outlines.
STYLE = {"svg.hashsalt": "fleetcast", "svg.fonttype": "none", "font.size": 9, "axes.spines.top": False,
         "axes.spines.right": False, "axes.grid": True, "grid.alpha": 0.3}
# A model keeps its colour on every plot of the page. Legible on white (the horizon plot) and over the
# dimmed raster (the samples); no green, which is the ground truth's.
PALETTE = ("#3b8eea", "#ff8c1a", "#b26cff", "#ff4d4d", "#00e5ff", "#f0e442", "#e377c2", "#a0a0a0", "#8c564b")


def model_colours(names: list[str]) -> dict[str, str]:
    return {name: PALETTE[i % len(PALETTE)] for i, name in enumerate(sorted(names))}


def horizon_series(metrics: dict[str, Any], subset: str = "overall") -> dict[str, list[tuple[float, float, float]]]:
    """{model: [(horizon_s, ade_m, fde_m)]} for the trajectory models, horizons with windows only."""
    out = {}
    for name, res in metrics.items():
        points = [(m["horizon_s"], m["ade_m"], m["fde_m"]) for m in res.get(subset, [])
                  if m.get("count") and m.get("ade_m") is not None]
        if points:
            out[name] = sorted(points)
    return out


def horizon_svg(metrics: dict[str, Any], subset: str = "overall") -> bytes:
    series = horizon_series(metrics, subset)
    colours = model_colours(list(series))
    with DRAW_LOCK, matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(9.0, 3.4), layout="constrained")
        ade_ax, fde_ax = fig.subplots(1, 2, sharex=True)
        for name, points in series.items():
            h, ade, fde = zip(*points, strict=True)
            ade_ax.plot(h, ade, marker="o", color=colours[name], label=name)
            fde_ax.plot(h, fde, marker="o", color=colours[name], label=name)
        for ax, what in ((ade_ax, "ADE"), (fde_ax, "FDE")):
            ax.set_title(f"{what} against horizon ({subset})")
            ax.set_xlabel("horizon (s)")
            ax.set_ylabel(f"{what} (m)")
            ax.set_ylim(bottom=0)
        if series:
            fde_ax.legend(loc="upper left", fontsize=8, frameon=False)
        else:
            ade_ax.text(0.5, 0.5, "no trajectory model was evaluated", ha="center", transform=ade_ax.transAxes)
        return _svg(fig)


def _svg(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="svg", metadata={"Date": None})
    return buf.getvalue()
