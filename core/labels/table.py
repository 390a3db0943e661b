"""LabelTable: a FeatureTable of label columns plus the per-log side table its index columns refer to.

Columns hold small integers (lane_index, junction_index, exit_lane_index, sequence ids); the side table
maps them back to map ids and lane sequences. It travels inside the table's bytes under one extra key,
which FeatureTable.from_bytes ignores, so any reader of feature tables can still read the columns.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field

import numpy as np

from core.errors import FleetcastError
from core.features.table import FeatureTable

SIDE_TABLE_VERSION = 1


@dataclass(slots=True)
class SideTable:
    lanes: list[str] = field(default_factory=list)  # lane_index / exit lane index -> lane id (sorted ids)
    junctions: list[str] = field(default_factory=list)  # junction_index -> junction id (sorted ids)
    sequences: list[list[int]] = field(default_factory=list)  # sequence id -> lane indices, in order

    def sequence_lane_ids(self, sequence_id: int) -> list[str]:
        return [self.lanes[i] for i in self.sequences[sequence_id]]

    def to_json(self) -> str:
        doc = {"version": SIDE_TABLE_VERSION, "lanes": self.lanes, "junctions": self.junctions,
               "sequences": self.sequences}
        return json.dumps(doc, separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str) -> SideTable:
        doc = json.loads(text)
        if doc.get("version") != SIDE_TABLE_VERSION:
            raise FleetcastError("unsupported label side-table version", version=doc.get("version"))
        return cls(list(doc["lanes"]), list(doc["junctions"]), [list(s) for s in doc["sequences"]])


@dataclass(slots=True)
class LabelTable(FeatureTable):
    side: SideTable = field(default_factory=SideTable)

    def take(self, index: np.ndarray) -> LabelTable:
        t = FeatureTable.take(self, index)
        return LabelTable(t.road_test_id, t.obstacle_ids, t.timestamps_ns, t.columns, self.side)

    def to_bytes(self, extra: dict[str, np.ndarray] | None = None) -> bytes:
        return FeatureTable.to_bytes(self, {**(extra or {}), "__side_table": np.array(self.side.to_json())})

    @classmethod
    def from_bytes(cls, data: bytes) -> LabelTable:
        t = FeatureTable.from_bytes(data)
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            if "__side_table" not in z.files:
                raise FleetcastError("feature table has no label side table", road_test_id=t.road_test_id)
            side = SideTable.from_json(str(z["__side_table"]))
        return cls(t.road_test_id, t.obstacle_ids, t.timestamps_ns, t.columns, side)
