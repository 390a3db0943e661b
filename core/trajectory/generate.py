"""Candidates for one obstacle (intention paths x longitudinal profiles x lateral profiles), their
sub-costs in one array operation, and the posterior prior * exp(-C) / Z."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels.lane_geometry import wrap
from core.trajectory.config import GenerationConfig
from core.trajectory.cost import COST_STEP_S, CostWeights, cost_stride, sub_costs, total_cost
from core.trajectory.profiles import lateral, longitudinal_batch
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
    xy: np.ndarray  # (C, T + 1, 2) map frame, the current position first; (C, len(steps), 2) if `steps`
    intention: np.ndarray  # (C,) index into the intentions
    prior: np.ndarray  # (C,) the intention's prior
    feasible: np.ndarray  # (C,) bool
    sub_costs: np.ndarray  # (C, 3)
    names: list[str]
    steps: np.ndarray | None = None  # the time steps `xy` holds when not all (candidates_batch full=False)
    recipe: _Recipe | None = None  # what trajectory() rebuilds a candidate's whole trajectory from

    def __len__(self) -> int:
        return len(self.intention)

    def trajectory(self, index: int) -> np.ndarray:
        """(T + 1, 2) candidate `index`'s trajectory at every time step."""
        return self.xy[index] if self.steps is None else self.recipe.trajectory(int(index))


@dataclass(slots=True)
class _Recipe:
    """One obstacle's profiles and paths: the parts every candidate is assembled from."""

    paths: list[ReferencePath]
    s0: np.ndarray  # (P,) the obstacle's arclength on each path
    l0: np.ndarray  # (P,) its lateral offset
    slope: np.ndarray  # (P,)
    lon_s: np.ndarray  # (L, T + 1)
    speed: float
    lateral_profiles: int  # K
    cfg: GenerationConfig

    def trajectory(self, index: int) -> np.ndarray:
        n_l, n_k = self.lon_s.shape[0], self.lateral_profiles
        p, rest = divmod(index, n_l * n_k)
        li, k = divmod(rest, n_k)
        s_row = self.lon_s[li: li + 1]
        # The same element-wise operations as the batch, on one candidate: the same numbers.
        lat = lateral(self.l0[p: p + 1], self.slope[p: p + 1], s_row[None], np.array([self.speed]), self.cfg)[0, 0, k]
        ref, head = self.paths[p].at(self.s0[p] + s_row[0])
        return ref + lat[:, None] * np.stack([-np.sin(head), np.cos(head)], axis=-1)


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
        return self.candidates.trajectory(int(self.top[0]))[1:]


def candidates(state: ObstacleState, intentions: list[Intention], cfg: GenerationConfig,
               ego_plan: np.ndarray | None = None) -> CandidateSet:
    return candidates_batch([state], [intentions], cfg, [ego_plan])[0]


def candidates_batch(states: list[ObstacleState], intentions: list[list[Intention]], cfg: GenerationConfig,
                     ego_plans: list[np.ndarray | None] | None = None, full: bool = True) -> list[CandidateSet]:
    """The candidates of many obstacles in one pass of array operations: element for element what
    `candidates` gives each alone (tests/core/trajectory), at a fraction of the per-obstacle overhead
    (the onboard frame and the evaluation stage generate for every vehicle at once).

    With `full=False` the positions are built only at the time steps the cost and the copy check read
    (CandidateSet.steps, 10 of 81); CandidateSet.trajectory rebuilds any candidate's whole trajectory,
    the same numbers as the full build. What ranks candidates is unchanged; a frame costs a fraction."""
    if any(not its for its in intentions):
        raise ValueError("an obstacle needs at least one intention to generate trajectories")
    speed = np.array([st.speed_mps for st in states], dtype=np.float64)
    lon = longitudinal_batch(speed, np.array([st.accel_mps2 for st in states], dtype=np.float64), cfg)
    counts = np.array([len(its) for its in intentions])
    owner = np.repeat(np.arange(len(states)), counts)  # (P,) the obstacle of each path
    flat = [it for its in intentions for it in its]
    s0, l0, path_heading = _project(flat, owner, states)
    heading = np.array([st.heading for st in states], dtype=np.float64)
    slope = np.tan(np.clip(wrap(heading[owner] - path_heading), -1.0, 1.0))
    steps = None if full else _sampled_steps(cfg)
    lon_s = lon.s[owner] if steps is None else lon.s[owner][..., steps]  # (P, L, T + 1 or len(steps))
    lat = lateral(l0, slope, lon_s, speed[owner], cfg)  # (P, L, K, T + 1 or len(steps))
    refs, heads = zip(*(it.path.at(s0[i] + lon_s[i]) for i, it in enumerate(flat)), strict=True)
    ref, head = np.stack(refs), np.stack(heads)  # (P, L, T + 1, 2), (P, L, T + 1)
    normal = np.stack([-np.sin(head), np.cos(head)], axis=-1)
    xy = ref[:, :, None] + lat[..., None] * normal[:, :, None]  # (P, L, K, T + 1, 2)
    n_p, n_l, n_k = xy.shape[:3]
    xy = xy.reshape(n_p * n_l * n_k, -1, 2)
    path_of = np.repeat(np.arange(n_p), n_l * n_k)
    feasible = np.broadcast_to(lon.feasible[owner][:, :, None], (n_p, n_l, n_k)).copy()
    if cfg.lateral_hold:
        # Holding an offset is staying within the path's lane, not a lane change left unfinished: the
        # hold profile of a path the obstacle is not on (a neighbour lane's) is no candidate.
        feasible[np.abs(l0) > HOLD_MAX_OFFSET_M, :, -1] = False
    feasible = feasible.ravel()
    # Grid points can give the same trajectory (every end time of a zero mean acceleration from zero
    # acceleration; every lateral profile of an obstacle on the centre line). Copies would share out
    # the probability of one trajectory and fill the top k with it: keep the first of each.
    probes = _copy_probes(cfg.steps)
    feasible &= _first_of_copies(xy[:, probes if steps is None else np.searchsorted(steps, probes)], owner[path_of])
    prior = np.array([it.prior for it in flat], dtype=np.float64)[path_of]
    plans = _candidate_plans(ego_plans, owner[path_of], cfg)
    if steps is None:
        sub = sub_costs(xy[:, : cfg.cost_steps + 1], cfg.step_s, plans)
    else:
        # The cost reads every COST_STEP_S: the sampled steps start with those, so at that step the
        # same points give the same sub-costs.
        stride = cost_stride(cfg.step_s)
        n_cost = cfg.cost_steps // stride + 1
        sub = sub_costs(xy[:, :n_cost], COST_STEP_S, None if plans is None else plans[:, ::stride])
    out, lo = [], 0
    for i, its in enumerate(intentions):
        first_path = lo // (n_l * n_k)
        hi = lo + len(its) * n_l * n_k
        recipe = None
        if steps is not None:
            pr = slice(first_path, first_path + len(its))
            recipe = _Recipe([it.path for it in its], s0[pr], l0[pr], slope[pr], lon.s[i], float(speed[i]), n_k, cfg)
        out.append(CandidateSet(xy[lo:hi], path_of[lo:hi] - first_path, prior[lo:hi], feasible[lo:hi], sub[lo:hi],
                                [it.name for it in its], steps, recipe))
        lo = hi
    return out


def _sampled_steps(cfg: GenerationConfig) -> np.ndarray | None:
    """The cost's samples (0, stride, ..., cost_steps) first, then the copy check's other probes; None
    (build every step) for a step size whose probes would fall between the cost's samples."""
    cost = list(range(0, cfg.cost_steps + 1, cost_stride(cfg.step_s)))
    steps = sorted(set(cost) | set(_copy_probes(cfg.steps)))
    return np.array(steps) if steps[: len(cost)] == cost else None


def _copy_probes(n: int) -> list[int]:
    return sorted({min(n, k) for k in (10, 20, 40, 80, n)})


def _project(paths: list[Intention], owner: np.ndarray, states: list[ObstacleState]) -> tuple[np.ndarray, ...]:
    """(s, l, path heading) (P,) of each path's obstacle on it; obstacles of a frame share a few
    routes, so each route projects all its obstacles at once."""
    x = np.array([st.x for st in states], dtype=np.float64)[owner]
    y = np.array([st.y for st in states], dtype=np.float64)[owner]
    out = np.zeros((3, len(paths)))
    groups: dict[int, list[int]] = {}
    for p, it in enumerate(paths):
        groups.setdefault(id(it.path), []).append(p)
    for members in groups.values():
        rows = np.array(members)
        out[:, rows] = paths[members[0]].path.project_many(x[rows], y[rows])
    return out[0], out[1], out[2]


def _candidate_plans(plans: list[np.ndarray | None] | None, owner: np.ndarray,
                     cfg: GenerationConfig) -> np.ndarray | None:
    """(C, T + 1, 2) each candidate's obstacle's ego plan; NaN (a zero collision term, as without a
    plan) for obstacles without one; None when no obstacle has one."""
    if plans is None or all(p is None for p in plans):
        return None
    steps = cfg.cost_steps + 1
    stacked = np.full((len(plans), steps, 2), np.nan)
    for i, plan in enumerate(plans):
        if plan is not None:
            stacked[i, : min(steps, len(plan))] = plan[:steps]
    return stacked[owner]


_COPY_TOLERANCE_M = 0.01


def _first_of_copies(at_probes: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """(C,) True for the first of each group of one obstacle's candidates that agree within 1 cm at
    1, 2, 4 and 8 s and the last sample (`at_probes`, (C, probes, 2)), compared on a 1 cm grid."""
    xy = at_probes
    key = np.round(xy.reshape(len(xy), -1) / _COPY_TOLERANCE_M).astype(np.int64)
    _, first = np.unique(np.column_stack([owner, key]), axis=0, return_index=True)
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
