"""Tuning data: for each datum (an obstacle at a timestamp with enough future) the sub-costs of its
ground-truth future and of M candidates sampled from what the generator offers it.

Drop rule (documented in docs/trajectory-generation.md): a ground truth is left out when, on the cost
samples, its acceleration exceeds `max_truth_accel_mps2` or its speed `max_truth_speed_mps` (tracking
glitches, not driving), or it passes within `min_truth_ego_distance_m` of the ego's planned position
at the same time (a near-collision is not what the driver chose), or (with the default
truth = "nearest_candidate") no candidate comes within `max_positive_distance_m` of it (a manoeuvre the
generator cannot express). Candidates within `min_negative_distance_m` of the truth are not
negatives; a datum with no negative left teaches nothing and is left out too.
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
class DatumCosts:
    truth: np.ndarray  # (3,) sub-costs of the truth (or of the candidate nearest to it)
    negatives: np.ndarray  # (m <= M, 3)
    pool: np.ndarray  # (C, 3) sub-costs of every feasible candidate
    pool_distance_m: np.ndarray  # (C,) mean distance to the truth over the cost horizon
    pool_log_prior: np.ndarray  # (C,)


@dataclass(slots=True)
class TuningData:
    """Per datum the hinge's inputs, plus every feasible candidate with its distance to the truth: a
    full evaluation of any θ (which candidate wins, how far it is from what happened) needs no new
    generation, because the candidates do not depend on θ."""

    truth: np.ndarray  # (N, 3) sub-costs of the ground truth
    negatives: np.ndarray  # (N, M, 3)
    mask: np.ndarray  # (N, M) bool: a sampled negative (rows with fewer candidates are padded)
    group: np.ndarray  # (N,) the datum's log, for splits by log
    pool: np.ndarray  # (N, C, 3) every feasible candidate's sub-costs, padded
    pool_distance_m: np.ndarray  # (N, C), inf where padded
    pool_log_prior: np.ndarray  # (N, C)
    dropped: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.truth)

    def take(self, rows: np.ndarray) -> TuningData:
        return TuningData(self.truth[rows], self.negatives[rows], self.mask[rows], self.group[rows], self.pool[rows],
                          self.pool_distance_m[rows], self.pool_log_prior[rows], dict(self.dropped))

    @classmethod
    def stack(cls, parts: list[tuple[DatumCosts, int]], negatives: int, dropped: Counter) -> TuningData:
        n = len(parts)
        width = max((len(c.pool) for c, _ in parts), default=1)
        truth, neg, mask = np.zeros((n, 3)), np.zeros((n, negatives, 3)), np.zeros((n, negatives), bool)
        group = np.zeros(n, np.int64)
        pool, dist, prior = np.zeros((n, width, 3)), np.full((n, width), np.inf), np.full((n, width), -np.inf)
        for i, (c, g) in enumerate(parts):
            truth[i], group[i] = c.truth, g
            neg[i, : len(c.negatives)], mask[i, : len(c.negatives)] = c.negatives, True
            k = len(c.pool)
            pool[i, :k], dist[i, :k], prior[i, :k] = c.pool, c.pool_distance_m, c.pool_log_prior
        return cls(truth, neg, mask, group, pool, dist, prior, dict(dropped))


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
                rng: np.random.Generator, ego_plan: np.ndarray | None = None) -> DatumCosts | str:
    """The tuning inputs of one datum, or why it is dropped.
    `truth_xy` (T + 1, 2) runs from the current position over at least the cost horizon."""
    n = gen.cost_steps + 1
    if len(truth_xy) < n:
        return "future shorter than the cost horizon"
    truth_xy = truth_xy[:n]
    reason = truth_drop_reason(truth_xy, gen.step_s, cfg, ego_plan)
    if reason is not None:
        return reason
    distance = np.mean(np.hypot(*(cands.xy[:, 1:n] - truth_xy[None, 1:]).transpose(2, 0, 1)), axis=1)
    distance = np.where(cands.feasible, distance, np.inf)
    nearest = int(np.argmin(distance))
    if cfg.truth == "nearest_candidate":
        if distance[nearest] > cfg.max_positive_distance_m:
            return "no candidate near the truth"
        truth_costs = cands.sub_costs[nearest]
    else:
        truth_costs = sub_costs(truth_xy, gen.step_s, ego_plan)
    # Negatives are what the positive is not: measured from the candidate standing for the truth (or
    # from the observed truth), and never the positive itself.
    if cfg.truth == "nearest_candidate":
        apart = np.mean(np.hypot(*(cands.xy[:, 1:n] - cands.xy[nearest, 1:n][None]).transpose(2, 0, 1)), axis=1)
    else:
        apart = distance
    usable = np.isfinite(distance) & (apart >= cfg.min_negative_distance_m)
    usable[nearest] = False
    if cfg.negatives_from == "same_intention":
        usable &= cands.intention == cands.intention[nearest]
    pool = np.flatnonzero(usable)
    if len(pool) == 0:
        return "no candidate differs from the truth"
    pick = pool if len(pool) <= cfg.negatives else np.sort(rng.choice(pool, cfg.negatives, replace=False))
    ok = np.flatnonzero(np.isfinite(distance) & (cands.prior > 0))
    return DatumCosts(truth_costs, cands.sub_costs[pick], cands.sub_costs[ok], distance[ok], np.log(cands.prior[ok]))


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
            parts.append((result, d.group))
    return TuningData.stack(parts, cfg.negatives, dropped)
