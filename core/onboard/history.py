"""Per-obstacle history buffers, frame by frame, bounded in time and count, and the `history`
features of the current frame built from them with the one function training uses
(core.features.history.history_columns, through current_history): what the models see onboard is
what they saw in training.

A buffer keeps a track's samples of the last `max_age_s` (the 2 s history plus a margin for the
interpolation at its oldest point), at most `max_samples` of them; a track not seen for `forget_after_s`
is dropped, and at most `max_tracks` are kept (the least recently seen go first). A frame older than
the last one is refused and changes nothing.

One difference from a log is unavoidable: offline a track's type is its majority over the whole log,
onboard over the samples seen so far (ties go to the earlier type either way).
"""

from __future__ import annotations

from collections import Counter, OrderedDict, deque
from dataclasses import dataclass

import numpy as np

from core.checks import number
from core.errors import FleetcastError
from core.features.history import HistoryConfig, current_history
from core.features.table import FeatureTable
from core.logs.contract import ObstacleType, PerceptionFrame
from core.logs.tracks import Track

_TYPE_ORDER = {t: i for i, t in enumerate(ObstacleType)}


class FrameOrderError(FleetcastError):
    """A frame arrived that is not newer than the last one."""

    kind = "frame_order"


@dataclass(frozen=True, slots=True)
class BufferConfig:
    max_age_s: float = 3.0
    max_samples: int = 64
    forget_after_s: float = 1.0
    max_tracks: int = 1024

    def __post_init__(self) -> None:
        number("buffer", "max_age_s", self.max_age_s, 0.0, 60.0, open_lo=True)
        number("buffer", "max_samples", self.max_samples, 2, 10_000, integer=True)
        number("buffer", "forget_after_s", self.forget_after_s, 0.0, 60.0, open_lo=True)
        number("buffer", "max_tracks", self.max_tracks, 1, 1_000_000, integer=True)


class ObstacleBuffers:
    def __init__(self, config: BufferConfig | None = None, history: HistoryConfig | None = None) -> None:
        config, history = config or BufferConfig(), history or HistoryConfig()
        span = (history.history_steps - 1) * history.step_s + history.max_gap_s
        if config.max_age_s < span:
            raise FleetcastError("buffers must hold the whole history window", max_age_s=config.max_age_s,
                                 needed_s=round(span, 3))
        self.config, self.history = config, history
        self._tracks: OrderedDict[str, deque] = OrderedDict()  # least recently seen first
        self._last_ns: int | None = None

    def __len__(self) -> int:
        return len(self._tracks)

    def samples(self, track_id: str) -> int:
        return len(self._tracks.get(track_id, ()))

    def add(self, frame: PerceptionFrame) -> None:
        t = int(frame.timestamp_ns)
        if self._last_ns is not None and t <= self._last_ns:
            raise FrameOrderError("frame is not newer than the last one", timestamp_ns=t, last_ns=self._last_ns)
        for o in frame.obstacles:
            buf = self._tracks.pop(o.track_id, None)
            if buf is None:
                buf = deque(maxlen=self.config.max_samples)
            buf.append((t, o.x, o.y, o.heading, o.vx, o.vy, o.length, o.width, o.type))
            self._tracks[o.track_id] = buf  # now the most recently seen
        self._last_ns = t
        oldest = t - int(self.config.max_age_s * 1e9)
        forget = t - int(self.config.forget_after_s * 1e9)
        for track_id in list(self._tracks):
            buf = self._tracks[track_id]
            if buf[-1][0] < forget:
                del self._tracks[track_id]
                continue
            while buf and buf[0][0] < oldest:
                buf.popleft()
        while len(self._tracks) > self.config.max_tracks:
            self._tracks.popitem(last=False)

    def track(self, track_id: str) -> Track:
        buf = self._tracks[track_id]
        cols = list(zip(*buf, strict=True))
        types = Counter(cols[8])
        best = max(types.values())
        kind = min((t for t, n in types.items() if n == best), key=_TYPE_ORDER.__getitem__)
        arr = [np.asarray(c, dtype=np.float64) for c in cols[1:8]]
        return Track(track_id, kind, np.asarray(cols[0], dtype=np.int64), *arr)

    @property
    def now_ns(self) -> int | None:
        return self._last_ns

    def current_tracks(self) -> dict[str, Track]:
        """The buffered tracks of every obstacle seen in the last frame."""
        now = self._last_ns
        return {tid: self.track(tid) for tid, buf in self._tracks.items() if buf[-1][0] == now}

    def history_now(self, road_test_id: str = "onboard", tracks: dict[str, Track] | None = None) -> FeatureTable:
        """The `history` rows, at the last frame's time, of every obstacle seen in that frame (`tracks`:
        current_tracks(), when the caller has it already)."""
        return current_history(road_test_id, self.current_tracks() if tracks is None else tracks, self.history)
