"""FeatureTable: rows keyed by (road_test_id, obstacle_id, timestamp_ns) with named array columns."""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.errors import FleetcastError


@dataclass(slots=True)
class FeatureTable:
    road_test_id: str
    obstacle_ids: np.ndarray  # (N,) unicode
    timestamps_ns: np.ndarray  # (N,) int64
    columns: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.timestamps_ns)

    def __post_init__(self) -> None:
        n = len(self.timestamps_ns)
        for name, col in self.columns.items():
            if len(col) != n:
                raise FleetcastError("feature column length differs from the key count", column=name)

    def keys(self) -> list[tuple[str, str, int]]:
        return [(self.road_test_id, str(o), int(t)) for o, t in zip(self.obstacle_ids, self.timestamps_ns, strict=True)]

    def take(self, index: np.ndarray) -> FeatureTable:
        return FeatureTable(
            self.road_test_id,
            self.obstacle_ids[index],
            self.timestamps_ns[index],
            {k: v[index] for k, v in self.columns.items()},
        )

    def align_to(self, other: FeatureTable) -> np.ndarray:
        """Row index into self for each key of `other`; raises if a key is missing."""
        pairs = zip(self.obstacle_ids, self.timestamps_ns, strict=True)
        lookup = {(str(o), int(t)): i for i, (o, t) in enumerate(pairs)}
        try:
            return np.array(
                [lookup[(str(o), int(t))] for o, t in zip(other.obstacle_ids, other.timestamps_ns, strict=True)],
                dtype=np.int64,
            )
        except KeyError as e:
            raise FleetcastError("feature key missing from table", road_test_id=self.road_test_id, key=str(e)) from e

    def to_bytes(self, extra: dict[str, np.ndarray] | None = None) -> bytes:
        """The shard format of docs/feature-store.md; `extra` entries (names starting "__") ride along."""
        buf = io.BytesIO()
        arrays = {f"col__{k}": v for k, v in self.columns.items()}
        np.savez_compressed(
            buf,
            __road_test_id=np.array(self.road_test_id),
            __obstacle_ids=self.obstacle_ids.astype(str),
            __timestamps_ns=self.timestamps_ns.astype(np.int64),
            **(extra or {}),
            **arrays,
        )
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> FeatureTable:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            cols = {k[len("col__"):]: z[k] for k in z.files if k.startswith("col__")}
            return cls(str(z["__road_test_id"]), z["__obstacle_ids"], z["__timestamps_ns"], cols)


def per_track_table(
    road_test_id: str,
    tracks: Mapping[str, Any],
    columns_of: Callable[[Any, np.ndarray, np.ndarray], dict[str, np.ndarray]],
    empty: dict[str, np.ndarray],
) -> FeatureTable:
    """One row per track sample, tracks in id order. `columns_of(track, times_s, xy)` gives a track's
    columns; `empty` gives the column shapes of a log without obstacles."""
    ids, stamps, parts = [], [], []
    for track_id, tr in sorted(tracks.items()):
        t_s = (tr.timestamps_ns - tr.timestamps_ns[0]) / 1e9
        parts.append(columns_of(tr, t_s, np.stack([tr.x, tr.y], axis=1)))
        ids.append(np.full(len(t_s), track_id))
        stamps.append(np.asarray(tr.timestamps_ns, dtype=np.int64))
    if not parts:
        return FeatureTable(road_test_id, np.zeros((0,), str), np.zeros((0,), np.int64), dict(empty))
    columns = {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}
    return FeatureTable(road_test_id, np.concatenate(ids), np.concatenate(stamps), columns)
