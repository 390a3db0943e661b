"""How a map upload is read (strict or tolerant, which projection), and the report of what a tolerant
import repaired or skipped (docs/map-format.md, "Import options and report")."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from core.errors import MapImportError

MAX_PROJECTION_CHARS = 1000
MAX_REPORT_ENTRIES = 1000  # per list; a map with more problems than this reports the first ones and a count


@dataclass(frozen=True)
class MapImportOptions:
    """`strict`: any element that needs repairing or skipping rejects the whole map (the behaviour of
    earlier versions). `projection`: the CRS of a Lanelet2 map's lat/lon nodes, any string pyproj reads
    (a proj string, `EPSG:32611`, WKT); the map frame is then that CRS's metres minus (`offset_x`,
    `offset_y`). Without it, a lat/lon map uses its <geoReference>, else a transverse Mercator."""

    strict: bool = False
    projection: str | None = None
    offset_x: float = 0.0
    offset_y: float = 0.0

    def __post_init__(self) -> None:
        if self.projection is not None and not 0 < len(self.projection) <= MAX_PROJECTION_CHARS:
            raise MapImportError("projection must be 1 to 1000 characters", option="projection")
        for name in ("offset_x", "offset_y"):
            value = getattr(self, name)
            if not math.isfinite(value) or abs(value) > 1e8:
                raise MapImportError("offset must be a finite number of metres within 1e8", option=name, value=value)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> MapImportOptions:
        data = data or {}
        return cls(strict=bool(data.get("strict", False)), projection=data.get("projection"),
                   offset_x=float(data.get("offset_x", 0.0)), offset_y=float(data.get("offset_y", 0.0)))


@dataclass
class ImportReport:
    """What a tolerant import did beyond reading: each entry names the element and says what and why."""

    repaired: list[dict[str, str]] = field(default_factory=list)
    skipped: list[dict[str, str]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=lambda: {"repaired": 0, "skipped": 0})

    def repair(self, element: str, element_id: str, what: str) -> None:
        self._add("repaired", {"element": element, "id": element_id, "repair": what})

    def skip(self, element: str, element_id: str, reason: str) -> None:
        self._add("skipped", {"element": element, "id": element_id, "reason": reason})

    def _add(self, kind: str, entry: dict[str, str]) -> None:
        self.counts[kind] += 1
        entries = getattr(self, kind)
        if len(entries) < MAX_REPORT_ENTRIES:
            entries.append(entry)

    def as_dict(self) -> dict[str, Any]:
        return {"repaired": self.repaired, "skipped": self.skipped, "counts": dict(self.counts)}
