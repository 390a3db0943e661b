"""Metrics for the candidate-classification models (junction exits, lane sequences) and their baselines.

A row counts when its label is a class index (>= 0; negative values are core.labels.classes.Special)
and it has at least one candidate. On those rows:

- `top1_accuracy`: the share whose most probable slot is the labelled one; ties go to the lowest slot
  (np.argmax), so the number is deterministic for the same probabilities.
- `nll`: the mean of -log p(label), p clipped to [1e-6, 1] so that one confident miss (p = 0, e.g. a
  label on a masked slot) costs -log(1e-6) ≈ 13.8 rather than infinity.
- `chance_top1_accuracy`: the mean of 1 / (number of candidates), what a uniform guess over the
  available slots scores; the reference a model's accuracy is read against.
- `by_candidates`: the same per number of available candidates (keys "1", "2", ...), since two exits
  and six exits are different problems.

Rates are None when no row counts.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from core.errors import ConfigError
from core.models.base import ClassPrediction

PROB_FLOOR = 1e-6


def labelled_rows(labels: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(N,) bool: the label is a class index (>= 0) and the row has at least one candidate."""
    labels = np.asarray(labels)
    return (labels >= 0) & np.asarray(mask, bool).any(axis=1)


def class_metrics(pred: ClassPrediction, labels: np.ndarray) -> dict[str, Any]:
    probs, mask = np.asarray(pred.probabilities, np.float64), np.asarray(pred.mask, bool)
    labels = np.asarray(labels).astype(np.int64)
    if probs.shape != mask.shape or probs.ndim != 2 or labels.shape != (len(probs),):
        raise ConfigError("class metrics need probabilities and mask (N, K) and labels (N,)",
                          probabilities=probs.shape, mask=mask.shape, labels=labels.shape)
    rows = np.flatnonzero(labelled_rows(labels, mask))
    if len(rows) and labels[rows].max() >= probs.shape[1]:
        raise ConfigError("a label is past the candidate slots", max_label=int(labels[rows].max()),
                          slots=probs.shape[1])
    p_true = np.clip(probs[rows, labels[rows]], PROB_FLOOR, 1.0)
    hit = np.argmax(probs[rows], axis=1) == labels[rows]
    n_cand = mask[rows].sum(axis=1)
    out = _summary(hit, p_true, n_cand)
    out["by_candidates"] = {str(int(c)): _summary(hit[n_cand == c], p_true[n_cand == c], n_cand[n_cand == c])
                            for c in np.unique(n_cand)}
    return out


def _summary(hit: np.ndarray, p_true: np.ndarray, n_cand: np.ndarray) -> dict[str, Any]:
    # "+ 0.0" turns -log(1) = -0.0 into 0.0, which reads better in a JSON report.
    if len(hit) == 0:
        return {"count": 0, "top1_accuracy": None, "nll": None, "chance_top1_accuracy": None}
    return {"count": int(len(hit)), "top1_accuracy": float(hit.mean()), "nll": float(-np.log(p_true).mean()) + 0.0,
            "chance_top1_accuracy": float((1.0 / n_cand).mean())}
