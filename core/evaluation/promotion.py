"""Whether a new bundle may replace the area's stable one: no worse on the same held-out rows.

Both bundles' trajectory models are evaluated on the new job's held-out windows (the evaluate stage
runs the stable bundle's models there too). For every trajectory model the two share, the new 3 s ADE
and FDE must be within tolerance of the stable's, overall and for each major behaviour (one with at
least `min_behaviour_count` windows): new <= stable * (1 + relative_tolerance) + absolute_tolerance_m.
Every failed comparison is listed in the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from core.checks import number


@dataclass(frozen=True, slots=True)
class PromotionConfig:
    horizon_s: float = 3.0
    relative_tolerance: float = 0.05
    absolute_tolerance_m: float = 0.02
    min_behaviour_count: int = 20

    def __post_init__(self) -> None:
        s = "promotion"
        number(s, "horizon_s", self.horizon_s, 0.0, 10.0, open_lo=True)
        number(s, "relative_tolerance", self.relative_tolerance, 0.0, 10.0)
        number(s, "absolute_tolerance_m", self.absolute_tolerance_m, 0.0, 100.0)
        number(s, "min_behaviour_count", self.min_behaviour_count, 1, 10**9, integer=True)


@dataclass(frozen=True, slots=True)
class Decision:
    promote: bool
    reason: str
    compared: int  # how many (model, subset, metric) comparisons were made


def _at(rows: list[dict], horizon: float) -> dict | None:
    return next((m for m in rows if abs(m["horizon_s"] - horizon) < 1e-9 and m.get("count", 0) > 0), None)


def compare(new: dict[str, Any], stable: dict[str, Any], cfg: PromotionConfig) -> Decision:
    """`new` and `stable` are evaluate-stage metrics (model name → result) on the same rows. A metric
    that is not finite fails (a diverged model reports NaN), and so does a trajectory model the stable
    bundle has and the new one lacks (promotion must never drop a model from the fleet)."""
    failures, compared = [], 0
    dropped = sorted(n for n in stable if "overall" in stable[n] and "overall" not in new.get(n, {}))
    if dropped:
        return Decision(False, f"the new bundle lacks trajectory model(s) {', '.join(dropped)} that stable has", 0)
    shared = sorted(n for n in new if n in stable and "overall" in new[n] and "overall" in stable[n])
    for name in shared:
        subsets = [("overall", new[name]["overall"], stable[name]["overall"])]
        for behaviour, rows in (stable[name].get("by_behaviour") or {}).items():
            base = _at(rows, cfg.horizon_s)
            if base is not None and base["count"] >= cfg.min_behaviour_count:
                subsets.append((behaviour, (new[name].get("by_behaviour") or {}).get(behaviour, []), rows))
        for subset, new_rows, stable_rows in subsets:
            a, b = _at(new_rows, cfg.horizon_s), _at(stable_rows, cfg.horizon_s)
            if b is None:
                continue
            for metric in ("ade_m", "fde_m"):
                compared += 1
                limit = b[metric] * (1 + cfg.relative_tolerance) + cfg.absolute_tolerance_m
                if a is None or not math.isfinite(a[metric]) or not math.isfinite(limit) or a[metric] > limit:
                    got = "missing" if a is None else f"{a[metric]:.3f}"
                    failures.append(f"{name} {subset} {cfg.horizon_s:g} s {metric[:3].upper()} {got} m > "
                                    f"{limit:.3f} m (stable {b[metric]:.3f} m)")
    if compared == 0:
        return Decision(False, "no trajectory model to compare with the stable bundle on these rows", 0)
    if failures:
        return Decision(False, "worse than stable: " + "; ".join(failures[:8])
                        + (f"; and {len(failures) - 8} more" if len(failures) > 8 else ""), compared)
    return Decision(True, f"no worse than stable in {compared} comparisons (3 s ADE/FDE, overall and per "
                          "major behaviour, within tolerance)", compared)
