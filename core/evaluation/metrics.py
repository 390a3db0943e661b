"""ADE / FDE at fixed horizons over evaluation windows, and the multi-modal metrics of Argoverse 2.

A window is one obstacle at one timestamp. Windows are taken every `stride_steps` along each track so
that near-identical consecutive windows do not dominate; a horizon counts a window only when the
ground truth covers that whole horizon (no partial futures), and 8 s is reported where logs reach it.

Multi-modal (Argoverse 2's definitions, at each horizon): of a model's k most probable modes, the one
with the smallest endpoint error is the best; minADE_k and minFDE_k are its ADE and FDE, the miss rate
is the share of windows whose minFDE_k exceeds MISS_THRESHOLD_M, and brier-minFDE_k adds (1 - p)² with
p the best mode's probability among the k (renormalised). A single-trajectory model has one mode of
probability 1, so its k = 6 figures equal its k = 1 figures. ADE / FDE are the most probable mode's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.checks import number, numbers

TYPE_NAMES = {0: "vehicle", 1: "pedestrian", 2: "bicycle", 3: "unknown"}
MODE_COUNTS = (1, 6)  # the k of minADE_k / minFDE_k, as Argoverse 2 reports
MISS_THRESHOLD_M = 2.0


@dataclass(frozen=True, slots=True)
class EvaluationConfig:
    stride_steps: int = 10  # one window per obstacle per second
    horizons_s: tuple[float, ...] = (1.0, 3.0, 8.0)
    min_history_points: int = 2
    moving_threshold_m: float = 1.0  # "moving": displaced more than this over 3 s
    step_s: float = 0.1

    def __post_init__(self) -> None:
        number("evaluation", "stride_steps", self.stride_steps, 1, 10_000, integer=True)
        numbers("evaluation", "horizons_s", self.horizons_s, 0.0, 10.0, open_lo=True)
        number("evaluation", "min_history_points", self.min_history_points, 1, 200, integer=True)
        number("evaluation", "moving_threshold_m", self.moving_threshold_m, 0.0, 1000.0)
        number("evaluation", "step_s", self.step_s, 0.0, 1.0, open_lo=True)


def select_windows(
    timestamps_ns: np.ndarray, obstacle_ids: np.ndarray, history_valid: np.ndarray, cfg: EvaluationConfig
) -> np.ndarray:
    """Row indices of evaluation windows: every `stride_steps`-th sample of each track (by time)."""
    order = np.lexsort((timestamps_ns, obstacle_ids))
    ids_sorted = obstacle_ids[order]
    starts = np.r_[0, np.flatnonzero(ids_sorted[1:] != ids_sorted[:-1]) + 1]
    rank = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
    enough_history = history_valid[order].sum(axis=1) >= cfg.min_history_points
    keep = (rank % cfg.stride_steps == 0) & enough_history
    return np.sort(order[keep])


@dataclass(slots=True)
class HorizonMetrics:
    horizon_s: float
    count: int
    ade_m: float | None
    fde_m: float | None
    modes: int = 1  # how many modes the model gave
    # k → {"min_ade_m", "min_fde_m", "miss_rate", "brier_min_fde_m"}, for k in MODE_COUNTS
    multimodal: dict[int, dict[str, float]] = field(default_factory=dict)

    def as_dict(self) -> dict:
        out = {"horizon_s": self.horizon_s, "count": self.count, "ade_m": self.ade_m, "fde_m": self.fde_m}
        if self.count:
            out["modes"] = self.modes
            for k, figures in self.multimodal.items():
                out.update({f"{name[:-2]}{k}_m" if name.endswith("_m") else f"{name}_{k}": v
                            for name, v in figures.items()})
        return out


def horizon_metrics(
    pred: np.ndarray, truth: np.ndarray, valid: np.ndarray, horizon_s: float, step_s: float,
    modes: np.ndarray | None = None, probabilities: np.ndarray | None = None,
    mode_counts: tuple[int, ...] = MODE_COUNTS,
) -> HorizonMetrics:
    """`pred` (N, T, 2) is the most probable trajectory; `modes` (N, K, T, 2) most probable first and
    `probabilities` (N, K) where the model is multi-modal; the multi-modal figures for each k of
    `mode_counts`."""
    steps = int(round(horizon_s / step_s))
    if truth.shape[1] < steps or pred.shape[1] < steps:
        return HorizonMetrics(horizon_s, 0, None, None)
    full = valid[:, :steps].all(axis=1)
    if not full.any():
        return HorizonMetrics(horizon_s, 0, None, None)
    err = np.linalg.norm(pred[full, :steps] - truth[full, :steps], axis=-1)
    if modes is None:
        modes, probabilities = pred[:, None], np.ones((len(pred), 1))
    mode_err = np.linalg.norm(modes[full, :, :steps] - truth[full, None, :steps], axis=-1)  # (n, K, steps)
    multimodal = {k: _best_of(mode_err[:, :k], probabilities[full, :k]) for k in mode_counts}
    return HorizonMetrics(horizon_s, int(full.sum()), float(err.mean()), float(err[:, -1].mean()),
                          int(modes.shape[1]), multimodal)


def _best_of(err: np.ndarray, probabilities: np.ndarray) -> dict[str, float]:
    """Argoverse 2's figures for (n, k, steps) errors of k modes and their probabilities."""
    fde = err[:, :, -1]
    best = fde.argmin(axis=1)
    rows = np.arange(len(best))
    min_fde = fde[rows, best]
    total = probabilities.sum(axis=1)
    p = np.divide(probabilities[rows, best], total, out=np.ones_like(total), where=total > 0)
    return {"min_ade_m": float(err[rows, best].mean(axis=-1).mean()), "min_fde_m": float(min_fde.mean()),
            "miss_rate": float((min_fde > MISS_THRESHOLD_M).mean()),
            "brier_min_fde_m": float((min_fde + (1.0 - p) ** 2).mean())}


@dataclass(slots=True)
class ModelEvaluation:
    overall: list[HorizonMetrics] = field(default_factory=list)
    by_type: dict[str, list[HorizonMetrics]] = field(default_factory=dict)
    moving: list[HorizonMetrics] = field(default_factory=list)
    by_behaviour: dict[str, list[HorizonMetrics]] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "overall": [m.as_dict() for m in self.overall],
            "moving": [m.as_dict() for m in self.moving],
            "by_type": {k: [m.as_dict() for m in v] for k, v in self.by_type.items()},
            "by_behaviour": {k: [m.as_dict() for m in v] for k, v in self.by_behaviour.items()},
        }


# The paper's Table II groups: lane changes to either side are one behaviour.
BEHAVIOUR_GROUPS = {"straight": (1,), "turn_left": (2,), "turn_right": (3,), "lane_change": (4, 5),
                    "stationary": (6,)}


def evaluate_predictions(
    pred: np.ndarray, truth: np.ndarray, valid: np.ndarray, types: np.ndarray, current_xy: np.ndarray,
    cfg: EvaluationConfig, behaviour: np.ndarray | None = None, modes: np.ndarray | None = None,
    probabilities: np.ndarray | None = None,
) -> ModelEvaluation:
    """Metrics overall, on moving obstacles, per type and, where scene labels exist, per behaviour
    (core.labels.classes.Behaviour codes, grouped as BEHAVIOUR_GROUPS)."""
    def at_all(mask: np.ndarray) -> list[HorizonMetrics]:
        m = None if modes is None else modes[mask]
        p = None if probabilities is None else probabilities[mask]
        return [horizon_metrics(pred[mask], truth[mask], valid[mask], h, cfg.step_s, m, p) for h in cfg.horizons_s]

    everything = np.ones(len(pred), dtype=bool)
    steps3 = int(round(3.0 / cfg.step_s))
    disp = np.linalg.norm(truth[:, min(steps3, truth.shape[1]) - 1] - current_xy, axis=-1)
    moving = valid[:, : min(steps3, valid.shape[1])].all(axis=1) & (disp > cfg.moving_threshold_m)
    result = ModelEvaluation(overall=at_all(everything), moving=at_all(moving))
    for code in np.unique(types):
        result.by_type[TYPE_NAMES.get(int(code), "unknown")] = at_all(types == code)
    if behaviour is not None:
        for name, codes in BEHAVIOUR_GROUPS.items():
            result.by_behaviour[name] = at_all(np.isin(behaviour, codes))
    return result
