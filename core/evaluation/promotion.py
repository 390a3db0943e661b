"""Whether a new bundle may replace the area's stable one: no worse on the same held-out rows.

Both bundles' trajectory models are evaluated on the new job's held-out windows (the evaluate stage
runs the stable bundle's models there too). For every trajectory model the two share, the new 3 s ADE
and FDE must be within tolerance of the stable's, overall and for each major behaviour (one with at
least `min_behaviour_count` windows): new <= stable * (1 + relative_tolerance) + absolute_tolerance_m.
Every failed comparison is listed in the reason.

What vehicles run is gated too: where both dispatches are given, each role's served model (as the new
bundle's manifest dispatches it) is held to the stable bundle's served model for that role, on the
role's windows, by the same rule. A job that dispatches a role to a worse model stays a candidate
although every model it reports is as good as the stable's.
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


def _within(new: float | None, stable: float, cfg: PromotionConfig) -> tuple[bool, float]:
    limit = stable * (1 + cfg.relative_tolerance) + cfg.absolute_tolerance_m
    ok = new is not None and math.isfinite(new) and math.isfinite(limit) and new <= limit
    return ok, limit


def _dispatch_failures(new: dict[str, Any], stable: dict[str, Any], cfg: PromotionConfig) -> tuple[list[str], int]:
    """Role by role (core.onboard.dispatch.served: role → model, ade_m, fde_m, windows)."""
    failures, compared = [], 0
    for role in sorted(set(new) & set(stable)):
        a, b = new[role], stable[role]
        for metric in ("ade_m", "fde_m"):
            compared += 1
            ok, limit = _within(a[metric], b[metric], cfg)
            if not ok:
                failures.append(f"dispatch {role} runs {a['model']}: {cfg.horizon_s:g} s {metric[:3].upper()} "
                                f"{a[metric]:.3f} m > {limit:.3f} m (stable runs {b['model']}: {b[metric]:.3f} m)")
    return failures, compared


def compare(new: dict[str, Any], stable: dict[str, Any], cfg: PromotionConfig,
            new_served: dict[str, Any] | None = None, stable_served: dict[str, Any] | None = None) -> Decision:
    """`new` and `stable` are evaluate-stage metrics (model name → result) on the same rows. A metric
    that is not finite fails (a diverged model reports NaN), and so does a trajectory model the stable
    bundle has and the new one lacks (promotion must never drop a model from the fleet). With both
    `*_served` (each bundle's dispatch scored on these rows), the dispatch is compared role by role."""
    failures, compared = [], 0
    if new_served is not None and stable_served is not None:
        failures, compared = _dispatch_failures(new_served, stable_served, cfg)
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
                ok, limit = _within(None if a is None else a[metric], b[metric], cfg)
                if not ok:
                    got = "missing" if a is None else f"{a[metric]:.3f}"
                    failures.append(f"{name} {subset} {cfg.horizon_s:g} s {metric[:3].upper()} {got} m > "
                                    f"{limit:.3f} m (stable {b[metric]:.3f} m)")
    if compared == 0:
        return Decision(False, "no trajectory model to compare with the stable bundle on these rows", 0)
    if failures:
        return Decision(False, "worse than stable: " + "; ".join(failures[:8])
                        + (f"; and {len(failures) - 8} more" if len(failures) > 8 else ""), compared)
    roles = ", and each role's dispatched model" if new_served is not None and stable_served is not None else ""
    return Decision(True, f"no worse than stable in {compared} comparisons (3 s ADE/FDE, overall and per "
                          f"major behaviour{roles}, within tolerance)", compared)
