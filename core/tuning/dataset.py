"""Tuning data: for each datum (an obstacle at a timestamp with enough future) the sub-costs of its
ground-truth future and of M candidates sampled from what the generator offers it.

Drop rule (documented in docs/trajectory-generation.md): a ground truth is left out when, on the cost
samples, its acceleration exceeds `max_truth_accel_mps2` or its speed `max_truth_speed_mps` (tracking
glitches, not driving), or it passes within `min_truth_ego_distance_m` of the ego's planned position
at the same time (a near-collision is not what the driver chose). Candidates within
`min_negative_distance_m` of the truth are not negatives; a datum with no negative left teaches
nothing and is left out too.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from core.trajectory.config import GenerationConfig
from core.trajectory.cost import kinematics, sub_costs
from core.trajectory.generate import CandidateSet, Intention, ObstacleState, candidates
from core.tuning.config import AutoTuneConfig


@dataclass(slots=True)
class TuningData:
    truth: np.ndarray  # (N, 3) sub-costs of the ground truth
    negatives: np.ndarray  # (N, M, 3)
    mask: np.ndarray  # (N, M) bool: a sampled negative (rows with fewer candidates are padded)
    group: np.ndarray  # (N,) the datum's log, for splits by log
    dropped: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.truth)

    def take(self, rows: np.ndarray) -> TuningData:
        return TuningData(self.truth[rows], self.negatives[rows], self.mask[rows], self.group[rows], dict(self.dropped))

    @classmethod
    def stack(cls, parts: list[tuple[np.ndarray, np.ndarray, int]], negatives: int, dropped: Counter) -> TuningData:
        n = len(parts)
        truth = np.zeros((n, 3))
        neg = np.zeros((n, negatives, 3))
        mask = np.zeros((n, negatives), bool)
        group = np.zeros(n, np.int64)
        for i, (t, c, g) in enumerate(parts):
            truth[i], group[i] = t, g
            neg[i, : len(c)], mask[i, : len(c)] = c, True
        return cls(truth, neg, mask, group, dict(dropped))


def truth_drop_reason(truth_xy: np.ndarray, step_s: float, cfg: AutoTuneConfig,
                      ego_plan: np.ndarray | None = None) -> str | None:
    """Why this ground truth (T + 1, 2, the current position first) is left out, or None."""
    k = kinematics(truth_xy, step_s)
    accel = np.hypot(k.tangential_mps2, k.normal_mps2)
    if not np.all(np.isfinite(truth_xy)):
        return "not finite"
    if accel.size and accel.max() > cfg.max_truth_accel_mps2:
        return "implausible acceleration"
    if k.speed_mps.size and k.speed_mps.max() > cfg.max_truth_speed_mps:
        return "implausible speed"
    if ego_plan is not None:
        d = np.hypot(*(truth_xy - ego_plan[: len(truth_xy)]).T)
        if np.nanmin(d[1:], initial=np.inf) < cfg.min_truth_ego_distance_m:
            return "unsafe: near the ego's plan"
    return None


def datum_costs(cands: CandidateSet, truth_xy: np.ndarray, gen: GenerationConfig, cfg: AutoTuneConfig,
                rng: np.random.Generator, ego_plan: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | str:
    """(truth sub-costs (3,), negatives' sub-costs (m <= M, 3)) of one datum, or why it is dropped.
    `truth_xy` (T + 1, 2) runs from the current position over at least the cost horizon."""
    n = gen.cost_steps + 1
    if len(truth_xy) < n:
        return "future shorter than the cost horizon"
    truth_xy = truth_xy[:n]
    reason = truth_drop_reason(truth_xy, gen.step_s, cfg, ego_plan)
    if reason is not None:
        return reason
    distance = np.mean(np.hypot(*(cands.xy[:, 1:n] - truth_xy[None, 1:]).transpose(2, 0, 1)), axis=1)
    pool = np.flatnonzero(cands.feasible & (distance >= cfg.min_negative_distance_m))
    if len(pool) == 0:
        return "no candidate differs from the truth"
    pick = pool if len(pool) <= cfg.negatives else np.sort(rng.choice(pool, cfg.negatives, replace=False))
    return sub_costs(truth_xy, gen.step_s, ego_plan), cands.sub_costs[pick]


@dataclass(slots=True)
class Datum:
    state: ObstacleState
    intentions: list[Intention]
    truth_xy: np.ndarray  # (T + 1, 2) the current position first
    group: int  # the datum's log
    ego_plan: np.ndarray | None = None


def tuning_data(datums: list[Datum], gen: GenerationConfig, cfg: AutoTuneConfig) -> TuningData:
    """Sub-costs of every datum's truth and sampled candidates, with the counts of what was dropped."""
    rng = np.random.default_rng(cfg.seed)
    parts, dropped = [], Counter()
    for d in datums:
        result = datum_costs(candidates(d.state, d.intentions, gen, d.ego_plan), d.truth_xy, gen, cfg, rng, d.ego_plan)
        if isinstance(result, str):
            dropped[result] += 1
        else:
            parts.append((result[0], result[1], d.group))
    return TuningData.stack(parts, cfg.negatives, dropped)
