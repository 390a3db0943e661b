"""Candidates for one obstacle (intention paths x longitudinal profiles x lateral profiles), their
sub-costs in one array operation, and the posterior prior * exp(-C) / Z."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels.lane_geometry import wrap
from core.trajectory.config import GenerationConfig
from core.trajectory.cost import CostWeights, sub_costs, total_cost
from core.trajectory.profiles import lateral, longitudinal
from core.trajectory.reference import ReferencePath

HOLD_MAX_OFFSET_M = 1.0  # beyond this from a path's centre line the obstacle is not in its lane


@dataclass(frozen=True, slots=True)
class ObstacleState:
    x: float
    y: float
    heading: float
    speed_mps: float
    accel_mps2: float = 0.0


@dataclass(frozen=True, slots=True)
class Intention:
    path: ReferencePath
    prior: float
    name: str  # what it stands for in reports: "lane_sequence 2", "exit sector 3", "straight"


@dataclass(slots=True)
class CandidateSet:
    xy: np.ndarray  # (C, T + 1, 2) map frame, the current position first
    intention: np.ndarray  # (C,) index into the intentions
    prior: np.ndarray  # (C,) the intention's prior
    feasible: np.ndarray  # (C,) bool
    sub_costs: np.ndarray  # (C, 3)
    names: list[str]

    def __len__(self) -> int:
        return len(self.intention)


@dataclass(slots=True)
class Generated:
    candidates: CandidateSet
    cost: np.ndarray  # (C,)
    probability: np.ndarray  # (C,) posterior, 0 where infeasible
    top: np.ndarray  # (k,) candidate indices, most probable first
    top_probability: np.ndarray  # (k,) renormalised over the top k

    @property
    def best(self) -> np.ndarray:
        """(T, 2) the most probable trajectory, without the current position."""
        return self.candidates.xy[self.top[0], 1:]


def candidates(state: ObstacleState, intentions: list[Intention], cfg: GenerationConfig,
               ego_plan: np.ndarray | None = None) -> CandidateSet:
    if not intentions:
        raise ValueError("an obstacle needs at least one intention to generate trajectories")
    lon = longitudinal(state.speed_mps, state.accel_mps2, cfg)
    proj = [p.path.project(state.x, state.y) for p in intentions]
    s0 = np.array([p[0] for p in proj])
    l0 = np.array([p[1] for p in proj])
    slope = np.tan(np.clip(wrap(state.heading - np.array([p[2] for p in proj])), -1.0, 1.0))
    lat = lateral(l0, slope, lon.s, state.speed_mps, cfg)  # (P, L, K, T + 1)
    refs, heads = zip(*(it.path.at(s0[i] + lon.s) for i, it in enumerate(intentions)), strict=True)
    ref, head = np.stack(refs), np.stack(heads)  # (P, L, T + 1, 2), (P, L, T + 1)
    normal = np.stack([-np.sin(head), np.cos(head)], axis=-1)
    xy = ref[:, :, None] + lat[..., None] * normal[:, :, None]  # (P, L, K, T + 1, 2)
    n_p, n_l, n_k = xy.shape[:3]
    xy = xy.reshape(n_p * n_l * n_k, -1, 2)
    intention = np.repeat(np.arange(n_p), n_l * n_k)
    feasible = np.broadcast_to(lon.feasible[None, :, None], (n_p, n_l, n_k)).copy()
    if cfg.lateral_hold:
        # Holding an offset is staying within the path's lane, not a lane change left unfinished: the
        # hold profile of a path the obstacle is not on (a neighbour lane's) is no candidate.
        feasible[np.abs(l0) > HOLD_MAX_OFFSET_M, :, -1] = False
    feasible = feasible.ravel()
    # Grid points can give the same trajectory (every end time of a zero mean acceleration from zero
    # acceleration; every lateral profile of an obstacle on the centre line). Copies would share out
    # the probability of one trajectory and fill the top k with it: keep the first of each.
    feasible &= _first_of_copies(xy)
    prior = np.array([it.prior for it in intentions], dtype=np.float64)[intention]
    costed = xy[:, : cfg.cost_steps + 1]
    return CandidateSet(xy, intention, prior, feasible, sub_costs(costed, cfg.step_s, ego_plan),
                        [it.name for it in intentions])


_COPY_TOLERANCE_M = 0.01


def _first_of_copies(xy: np.ndarray) -> np.ndarray:
    """(C,) True for the first of each group of candidates that agree within 1 cm at 1, 2, 4 and 8 s
    (and the last sample), compared on a 1 cm grid."""
    n = xy.shape[1] - 1
    probes = sorted({min(n, k) for k in (10, 20, 40, 80, n)})
    key = np.round(xy[:, probes].reshape(len(xy), -1) / _COPY_TOLERANCE_M).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    keep = np.zeros(len(xy), bool)
    keep[first] = True
    return keep


def posterior(cands: CandidateSet, weights: CostWeights | np.ndarray, top_k: int) -> Generated:
    cost = total_cost(cands.sub_costs, weights)
    ok = cands.feasible & (cands.prior > 0)
    logit = np.where(ok, np.log(np.where(ok, cands.prior, 1.0)) - cost, -np.inf)
    if not ok.any():
        logit = np.where(cands.feasible, -cost, -np.inf)
    logit = logit - np.max(logit)
    p = np.exp(logit)
    p /= p.sum()
    k = min(top_k, int(np.count_nonzero(p > 0)) or 1)
    top = np.argsort(-p, kind="stable")[:k]
    return Generated(cands, cost, p, top, p[top] / p[top].sum())


def generate(state: ObstacleState, intentions: list[Intention], weights: CostWeights | np.ndarray,
             cfg: GenerationConfig, ego_plan: np.ndarray | None = None) -> Generated:
    return posterior(candidates(state, intentions, cfg, ego_plan), weights, cfg.top_k)
