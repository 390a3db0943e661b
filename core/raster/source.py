"""Semantic-map rasters for feature-store rows, rendered on demand from the area's cached static layer
and each log's tracks: what the `semantic_map` sub-key resolves to in a training data loader.

The vehicle renders with the same render_raster from its own tracked obstacles; here the tracks come
from the recorded log, sampled only up to each row's timestamp (agents_from_tracks), so nothing after
the sample time reaches the raster.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence

import numpy as np

from core.logs.tracks import Track
from core.raster.agents import AgentsAtTime, agents_from_tracks
from core.raster.config import RasterConfig
from core.raster.errors import RasterError
from core.raster.render import render_raster
from core.raster.static_layer import StaticLayer


class SceneRasterSource:
    """Renders the raster of (log index, obstacle id, timestamp) rows; frames are cached per timestamp
    because the obstacles of one frame share their agents."""

    def __init__(self, static: StaticLayer, config: RasterConfig, tracks_by_log: Sequence[Mapping[str, Track]],
                 cache_frames: int = 256) -> None:
        self.static, self.config, self.tracks_by_log = static, config, list(tracks_by_log)
        self._frames: OrderedDict[tuple[int, int], AgentsAtTime] = OrderedDict()
        self._cache_frames = cache_frames

    def frame(self, log_index: int, timestamp_ns: int) -> AgentsAtTime:
        key = (int(log_index), int(timestamp_ns))
        agents = self._frames.get(key)
        if agents is None:
            agents = agents_from_tracks(self.tracks_by_log[key[0]], key[1], self.config.history_s,
                                        self.config.step_s, self.config.max_gap_s)
            self._frames[key] = agents
            if len(self._frames) > self._cache_frames:
                self._frames.popitem(last=False)
        else:
            self._frames.move_to_end(key)
        return agents

    def render(self, log_index: int, obstacle_id: str, timestamp_ns: int) -> np.ndarray:
        agents = self.frame(log_index, timestamp_ns)
        try:
            index = agents.index(str(obstacle_id))
        except RasterError:
            raise RasterError("obstacle not in its frame", log_index=int(log_index), obstacle_id=str(obstacle_id),
                              timestamp_ns=int(timestamp_ns)) from None
        return render_raster(self.static, agents, index, self.config).image

    def render_many(self, log_index: np.ndarray, obstacle_id: np.ndarray, timestamp_ns: np.ndarray) -> np.ndarray:
        """(N, S, S, 3) uint8 for N rows."""
        s = self.config.output_px
        out = np.empty((len(log_index), s, s, 3), np.uint8)
        for i, (li, oid, ts) in enumerate(zip(log_index, obstacle_id, timestamp_ns, strict=True)):
            out[i] = self.render(int(li), str(oid), int(ts))
        return out


def with_output_px(source: SceneRasterSource, output_px: int) -> SceneRasterSource:
    """The same scenes at another output size; the static layer does not depend on it, so it is shared."""
    import dataclasses

    if output_px == source.config.output_px:
        return source
    return SceneRasterSource(source.static, dataclasses.replace(source.config, output_px=output_px),
                             source.tracks_by_log, source._cache_frames)
