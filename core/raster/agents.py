"""All agents of one frame with their recent history: what the rasterizer draws over the static layer."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from core.checks import number
from core.features.annotate import type_code
from core.features.sampling import sample_track
from core.logs.tracks import Track
from core.raster.errors import RasterError

# Sample times closer than this are one time (sample_track's tolerance is 1 us too).
_EPS_NS = 1_000


@dataclass(frozen=True, slots=True, eq=False)
class AgentsAtTime:
    """A agents, H history samples each, oldest first and the current time last (map frame)."""

    track_ids: tuple[str, ...]
    xy: np.ndarray  # (A, H, 2) float64 centre positions, m
    heading: np.ndarray  # (A, H) float64 rad; 0 where not valid
    valid: np.ndarray  # (A, H) bool
    length: np.ndarray  # (A,) m, at the current time
    width: np.ndarray  # (A,) m
    types: np.ndarray  # (A,) int8, core.logs.contract.TYPE_CODES
    step_s: float  # between history samples

    def __post_init__(self) -> None:
        a = len(self.track_ids)
        h = self.valid.shape[1] if self.valid.ndim == 2 else -1
        shapes = {"xy": (a, h, 2), "heading": (a, h), "valid": (a, h), "length": (a,), "width": (a,),
                  "types": (a,)}
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise RasterError(f"agents.{name} must have shape {shape}", field=name,
                                  shape=getattr(self, name).shape)
        if self.valid.dtype != np.bool_:
            raise RasterError("agents.valid must be boolean", dtype=str(self.valid.dtype))

    @property
    def history_steps(self) -> int:
        return self.valid.shape[1]

    def index(self, track_id: str) -> int:
        try:
            return self.track_ids.index(track_id)
        except ValueError:
            raise RasterError("track not in this frame", track_id=track_id) from None


def agents_from_tracks(
    tracks: Mapping[str, Track] | Iterable[Track],
    timestamp_ns: int,
    history_s: float,
    step_s: float,
    max_gap_s: float = 0.25,
) -> AgentsAtTime:
    """Every track that has a sample at `timestamp_ns` (it is in that frame), resampled at
    timestamp_ns - k step_s for k = round(history_s / step_s) .. 0 with core.features.sampling.

    Only samples in [timestamp_ns - history_s - max_gap_s, timestamp_ns] are read, so an onboard buffer
    holding that window gives exactly what the full training log gives, and nothing after the frame can
    leak in. Agents are sorted by track id, so their order does not depend on the log's.
    Headings are interpolated as unit vectors, so they do not jump across +-pi. `types` is Track.type,
    the majority over the samples the caller's tracks hold, so a buffer may disagree with the full log
    where perception flickered; the raster does not draw types.
    """
    number("raster", "step_s", step_s, 0.0, 1.0, open_lo=True)
    number("raster", "history_s", history_s, 0.0, 60.0)
    number("raster", "max_gap_s", max_gap_s, 0.0, 10.0)
    steps = round(history_s / step_s) + 1
    offsets_s = -np.arange(steps - 1, -1, -1, dtype=np.float64) * step_s
    lo_ns = timestamp_ns - round((history_s + max_gap_s) * 1e9) - _EPS_NS
    hi_ns = timestamp_ns + _EPS_NS
    rows: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, float, float, int]] = []
    for track in tracks.values() if isinstance(tracks, Mapping) else tracks:
        ts = track.timestamps_ns
        a = int(np.searchsorted(ts, lo_ns, side="left"))
        b = int(np.searchsorted(ts, hi_ns, side="right"))
        if b == a or abs(int(ts[b - 1]) - timestamp_ns) > _EPS_NS:
            continue
        sl = slice(a, b)
        t_s = (ts[sl] - timestamp_ns).astype(np.float64) * 1e-9
        h = track.heading[sl]
        # Positions and heading unit vectors in one call: the same numbers as two.
        sampled, valid = sample_track(t_s, np.column_stack([track.x[sl], track.y[sl], np.cos(h), np.sin(h)]),
                                      offsets_s, max_gap_s)
        xy, unit = sampled[:, :2], sampled[:, 2:]
        heading = np.where(valid, np.arctan2(unit[:, 1], unit[:, 0]), 0.0)
        rows.append((track.track_id, xy, heading, valid, float(track.length[b - 1]), float(track.width[b - 1]),
                     type_code(track)))
    rows.sort(key=lambda r: r[0])
    n = len(rows)
    return AgentsAtTime(
        track_ids=tuple(r[0] for r in rows),
        xy=np.array([r[1] for r in rows], dtype=np.float64).reshape(n, steps, 2),
        heading=np.array([r[2] for r in rows], dtype=np.float64).reshape(n, steps),
        valid=np.array([r[3] for r in rows], dtype=bool).reshape(n, steps),
        length=np.array([r[4] for r in rows], dtype=np.float64),
        width=np.array([r[5] for r in rows], dtype=np.float64),
        types=np.array([r[6] for r in rows], dtype=np.int8),
        step_s=float(step_s),
    )
