"""The paper's Siamese objective for the cost weights θ, in torch.

L(θ) = mean over data and sampled candidates j of max(0, C(θ; truth) - C(θ; ξ_j) + δ): one scorer
C(θ; ·) = θ · sub-costs with one shared θ scores both towers (the truth and each candidate).

Normalisation, so that the hinge cannot be satisfied by scale alone: θ = softmax(w), on the simplex
Σ θ_k = 1 in the sub-costs' own units (all three are in m²/s⁴ or per-sample counts of the same order,
core.trajectory.cost). θ is non-negative by construction and cannot grow to push every pair past the
margin δ. Rescaling each sub-cost by its typical truth-candidate difference first was tried and
rejected: it inflates the sparse collision term (mostly zero differences, so a tiny scale), and on
planted data it recovered θ* with cosine 0.4-0.9 instead of 0.99 (docs/trajectory-generation.md).
A temperature fitted afterwards (`fit_temperature`) gives the posterior its sharpness, and the bundle
carries temperature * θ.

A sub-cost that never differs between truth and candidates (collision without any ego plan in the data)
has no gradient and is not identifiable: it is left out of the fit and set by `fill_unidentified`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from core.errors import TuningError
from core.trajectory.cost import APOLLO_DEFAULT, SUB_COSTS, CostWeights
from core.tuning.config import AutoTuneConfig
from core.tuning.dataset import TuningData


@dataclass(slots=True)
class TunedWeights:
    direction: np.ndarray  # (3,) θ, L1-normalised
    temperature: float
    identifiable: np.ndarray  # (3,) bool
    scale: np.ndarray  # (3,) mean absolute truth-candidate difference per sub-cost
    loss: list[float] = field(default_factory=list)  # every 10th step
    margin: float = 0.0
    validation_distance_m: float = float("nan")  # selection_distance on the data θ was chosen with
    margins_tried: list[dict] = field(default_factory=list)

    @property
    def weights(self) -> CostWeights:
        return CostWeights.from_array(self.temperature * self.direction)

    def as_dict(self) -> dict:
        return {"theta": dict(zip(SUB_COSTS, self.direction.round(6).tolist(), strict=True)),
                "temperature": round(self.temperature, 6),
                "temperature_at_bound": at_temperature_bound(self.temperature),
                "weights": {k: round(v, 6) for k, v in self.weights.as_dict().items()},
                "identifiable": dict(zip(SUB_COSTS, self.identifiable.tolist(), strict=True)),
                "typical_difference": dict(zip(SUB_COSTS, self.scale.round(6).tolist(), strict=True)),
                "final_loss": self.loss[-1] if self.loss else None, "margin": self.margin,
                "validation_distance_m": round(self.validation_distance_m, 4), "margins_tried": self.margins_tried}


def _pair_differences(data: TuningData) -> np.ndarray:
    """(pairs, 3) absolute truth-candidate sub-cost differences of every sampled pair."""
    return np.abs(data.negatives - data.truth[:, None, :])[data.mask]


def typical_difference(data: TuningData) -> np.ndarray:
    """(3,) mean absolute truth-candidate difference per sub-cost, for the report."""
    diff = _pair_differences(data)
    return diff.mean(axis=0) if len(diff) else np.zeros(3)


# A sub-cost is identifiable when it tells the truth from a candidate in at least this share and this
# number of pairs. The collision term does so only where a candidate runs into the ego's plan: about
# 0.5 % of pairs in simulated logs, where the ego is one car among many.
MIN_INFORMATIVE_SHARE = 0.001
MIN_INFORMATIVE_PAIRS = 50
_INFORMATIVE = 1e-6


def identifiable(data: TuningData) -> np.ndarray:
    diff = _pair_differences(data)
    if len(diff) == 0:
        return np.zeros(3, bool)
    informative = diff > _INFORMATIVE
    return (informative.mean(axis=0) >= MIN_INFORMATIVE_SHARE) & (informative.sum(axis=0) >= MIN_INFORMATIVE_PAIRS)


def fit_direction(data: TuningData, cfg: AutoTuneConfig,
                  margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[float]]:
    """(θ L1-normalised with 0 where not identifiable, identifiable mask, scale, loss every 10 steps)."""
    scale = typical_difference(data)
    ident = identifiable(data)
    if not ident.any():
        raise TuningError("no sub-cost tells the ground truth from its candidates in enough pairs: nothing to tune",
                          datums=len(data), pairs=int(data.mask.sum()))
    torch.manual_seed(cfg.seed)
    cols = np.flatnonzero(ident)
    diff = torch.as_tensor(data.truth[:, None, cols] - data.negatives[..., cols], dtype=torch.float64)
    mask = torch.as_tensor(data.mask, dtype=torch.float64)
    pairs = mask.sum().clamp_min(1.0)
    w = torch.zeros(len(cols), dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([w], lr=cfg.learning_rate)
    history = []
    for step in range(cfg.steps):
        opt.zero_grad()
        theta = torch.softmax(w, dim=0)
        loss = (torch.relu(diff @ theta + margin) * mask).sum() / pairs
        loss.backward()
        opt.step()
        if step % 10 == 0 or step == cfg.steps - 1:
            history.append(round(float(loss.detach()), 6))
    direction = np.zeros(3)
    direction[cols] = torch.softmax(w.detach(), dim=0).numpy()
    return direction, ident, scale, history


def fill_unidentified(direction: np.ndarray, identifiable: np.ndarray,
                      default: CostWeights = APOLLO_DEFAULT) -> np.ndarray:
    """Weights the data could not tune keep the default's ratio to the tuned ones (on the default's
    identifiable part), so an area without ego plans still avoids the ego onboard."""
    if identifiable.all():
        return direction
    d = default.as_array()
    ratio = direction[identifiable].sum() / max(d[identifiable].sum(), 1e-12)
    out = direction.copy()
    out[~identifiable] = d[~identifiable] * ratio
    return out / out.sum()


def rank_first(data: TuningData, theta: np.ndarray) -> float:
    """Share of data whose truth costs less than every sampled candidate under θ."""
    if len(data) == 0:
        return float("nan")
    c_truth = data.truth @ theta
    c_neg = np.where(data.mask, data.negatives @ theta, np.inf)
    return float(np.mean(c_truth < c_neg.min(axis=1)))


def truth_log_likelihood(data: TuningData, weights: np.ndarray) -> float:
    """Mean log posterior of the truth among itself and its candidates under exp(-C)."""
    logits = -np.concatenate([(data.truth @ weights)[:, None], np.where(data.mask, data.negatives @ weights, np.inf)],
                             axis=1)
    top = logits.max(axis=1, keepdims=True)
    lse = top[:, 0] + np.log(np.exp(logits - top).sum(axis=1))
    return float(np.mean(logits[:, 0] - lse))


def fit_temperature(data: TuningData, direction: np.ndarray) -> float:
    """The β that makes exp(-β θ·c) most likely to pick the truth: golden-section search on log β
    (the log-likelihood is concave in β)."""
    if len(data) == 0:
        return 1.0
    lo, hi = (float(np.log(b)) for b in TEMPERATURE_BOUNDS)
    g = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa = truth_log_likelihood(data, np.exp(a) * direction)
    fb = truth_log_likelihood(data, np.exp(b) * direction)
    for _ in range(60):
        if fa > fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = truth_log_likelihood(data, np.exp(a) * direction)
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = truth_log_likelihood(data, np.exp(b) * direction)
    return float(np.exp(0.5 * (lo + hi)))


TEMPERATURE_BOUNDS = (1e-4, 1e4)


def at_temperature_bound(temperature: float) -> bool:
    """The likelihood still rose at the edge of the search: the posterior is as sharp (or as flat) as
    the search allows, and the report says so."""
    lo, hi = TEMPERATURE_BOUNDS
    return temperature < lo * 1.01 or temperature > hi / 1.01


def selection_distance(data: TuningData, weights: np.ndarray) -> float:
    """A full evaluation of θ: the mean distance (m, over the cost horizon) between each datum's truth
    and the candidate the posterior prior * exp(-C) ranks first."""
    if len(data) == 0:
        return float("nan")
    logit = data.pool_log_prior - np.where(np.isfinite(data.pool_distance_m), data.pool @ weights, np.inf)
    best = np.argmax(logit, axis=1)
    return float(np.mean(data.pool_distance_m[np.arange(len(data)), best]))


def tune(train: TuningData, validation: TuningData | None, cfg: AutoTuneConfig) -> TunedWeights:
    held = validation if validation is not None and len(validation) else train
    best: TunedWeights | None = None
    tried = []
    for margin in cfg.margins:
        direction, ident, scale, history = fit_direction(train, cfg, margin)
        direction = fill_unidentified(direction, ident)
        tuned = TunedWeights(direction, fit_temperature(held, direction), ident, scale, history, margin)
        tuned.validation_distance_m = selection_distance(held, tuned.weights.as_array())
        tried.append({"margin": margin, "theta": dict(zip(SUB_COSTS, direction.round(6).tolist(), strict=True)),
                      "validation_distance_m": round(tuned.validation_distance_m, 4)})
        if best is None or tuned.validation_distance_m < best.validation_distance_m:
            best = tuned
    best.margins_tried = tried
    return best
