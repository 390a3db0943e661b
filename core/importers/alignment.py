"""Align a scenario to its area frame by a pure translation solved from matched lanelet geometry.

CommonRoad scenarios cut from one recording (e.g. every `USA_Lanker-2_*`) carry the same lanelets, each
file shifted by its own offset. Logs of one area must share one map frame, so each scenario's offset to
the reference scenario is solved from the lanelet bound points, which match one to one by lanelet id.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import ImportDataError

# The source rounds coordinates to 1e-4 m, so a true pure translation leaves a residual of that order
# (measured: std ~2e-5 m, max 1.4e-4 m). Anything near a centimetre means the geometry itself differs.
DEFAULT_MAX_RESIDUAL_STD_M = 1e-3
DEFAULT_MAX_RESIDUAL_M = 1e-2


@dataclass(frozen=True, slots=True)
class Translation:
    """`offset_m` is added to a scenario's coordinates to bring them into the reference frame."""

    offset_m: tuple[float, float]
    residual_std_m: float
    residual_max_m: float
    n_points: int


def solve_translation(
    reference: dict[str, np.ndarray],
    other: dict[str, np.ndarray],
    *,
    source: Path | str | None = None,
    max_residual_std_m: float = DEFAULT_MAX_RESIDUAL_STD_M,
    max_residual_m: float = DEFAULT_MAX_RESIDUAL_M,
) -> Translation:
    """Least-squares translation (the mean point difference) from `other` onto `reference`.

    Both map lanelet id -> (M, 2) bound points. The lanelet id sets must be equal: the area map is
    built from the reference alone, so a lanelet it lacks would leave that scenario's traffic off-map.
    """
    where = {"file": str(source) if source is not None else None}
    missing = sorted(set(reference) - set(other))
    extra = sorted(set(other) - set(reference))
    if missing or extra:
        raise ImportDataError(
            "lanelet ids differ from the area's reference scenario",
            **where,
            missing=",".join(missing[:5]) or None,
            extra=",".join(extra[:5]) or None,
        )
    if not reference:
        raise ImportDataError("scenario has no lanelets to align on", **where)
    diffs = []
    for lanelet_id in sorted(reference):
        ref_pts, pts = reference[lanelet_id], other[lanelet_id]
        if ref_pts.shape != pts.shape:
            raise ImportDataError(
                "lanelet has a different number of bound points than in the reference scenario",
                **where,
                lanelet=lanelet_id,
            )
        diffs.append(ref_pts - pts)
    d = np.concatenate(diffs, axis=0)
    offset = d.mean(axis=0)
    residual = np.linalg.norm(d - offset, axis=1)
    t = Translation(
        offset_m=(float(offset[0]), float(offset[1])),
        residual_std_m=float(residual.std()),
        residual_max_m=float(residual.max()),
        n_points=int(d.shape[0]),
    )
    if t.residual_std_m > max_residual_std_m or t.residual_max_m > max_residual_m:
        raise ImportDataError(
            "lanelet geometry is not a pure translation of the reference scenario",
            **where,
            residual_std_m=f"{t.residual_std_m:.3g}",
            residual_max_m=f"{t.residual_max_m:.3g}",
        )
    return t
