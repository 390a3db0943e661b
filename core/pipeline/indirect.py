"""The indirect pipeline on feature rows: intention priors from the exit and lane-sequence models,
trajectories generated along the intentions' paths, θ tuned per area (the `tune` stage) and the
generated trajectories evaluated beside the direct models (the `evaluate` stage)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from core.errors import TuningError
from core.evaluation.metrics import evaluate_predictions
from core.labels.lane_geometry import LaneGeometry
from core.logs.contract import DriveLog
from core.models.base import PredictionModel, TrainingData
from core.pipeline.config import JobConfig
from core.trajectory.cost import APOLLO_DEFAULT, UNIFORM, CostWeights
from core.trajectory.ego_plan import plan_positions
from core.trajectory.generate import Intention, ObstacleState, candidates_batch, posterior
from core.trajectory.intentions import row_intentions
from core.trajectory.state import states_from_history
from core.tuning.dataset import Datum, TuningData, tuning_data
from core.tuning.siamese import fit_temperature, rank_first, selection_distance, tune

Progress = Callable[[float, dict[str, Any]], None]
VEHICLE = 0
# Metric names of the indirect pipeline, one per θ: tuned, Apollo's defaults, uniform.
GENERATION_BATCH = 64  # vehicles generated in one batch (candidates_batch): the memory of a few frames
GENERATION_ROWS = {"tuned": "generation", "apollo": "generation_apollo", "uniform": "generation_uniform"}
_SCENE_COLUMNS = ("lane_index", "scenario", "exit_slot_lanes", "lane_sequence_candidates")


def _noop(_f: float, _c: dict[str, Any]) -> None:
    return None


def skip_reason(data: TrainingData) -> str | None:
    if data.labels is None or data.sequences is None:
        return "needs the area's map: paths come from its lane graph"
    if not (data.features["history"]["type"] == VEHICLE).any():
        return "no vehicle rows"
    return None


def _priors(models: dict[str, PredictionModel], data: TrainingData) -> dict[str, np.ndarray | None]:
    from core.pipeline.steps import skip_reason as model_skip

    out: dict[str, np.ndarray | None] = {"junction_exit": None, "lane_sequence": None}
    for name in out:
        model = models.get(name)
        if model is not None and model_skip(model, data) is None:
            out[name] = model.predict_classes(data).probabilities
    return out


def row_inputs(data: TrainingData, rows: np.ndarray, geom: LaneGeometry, cfg: JobConfig,
                priors: dict[str, np.ndarray | None]) -> list[tuple[ObstacleState, list[Intention]]]:
    hist = {k: v[rows] for k, v in data.features["history"].items()}
    states = states_from_history(hist, cfg.annotate.step_s, cfg.generation)
    exit_p, seq_p = priors["junction_exit"], priors["lane_sequence"]
    out = []
    for state, r in zip(states, rows.tolist(), strict=True):
        scene = {c: data.labels[c][r] for c in _SCENE_COLUMNS}
        seqs = data.sequences[int(data.log_index[r])] if data.log_index is not None else data.sequences[0]
        out.append((state, row_intentions(geom, state, scene, seqs, cfg.generation,
                                          None if exit_p is None else exit_p[r], None if seq_p is None else seq_p[r])))
    return out


def ego_plans(data: TrainingData, rows: np.ndarray, logs: list[DriveLog] | None, cfg: JobConfig) -> list:
    """Per row the ego's planned positions over the generation horizon (None without a plan), from
    the row's log (`logs` aligned with data.log_index; None: no plans at all)."""
    out: list[np.ndarray | None] = [None] * len(rows)
    if not logs or data.log_index is None or data.keys is None:
        return out
    gen = cfg.generation
    for li, log in enumerate(logs):
        sel = np.flatnonzero(data.log_index[rows] == li)
        if len(sel) == 0:
            continue
        plans = plan_positions(log, data.keys["timestamp_ns"][rows[sel]], gen.step_s, gen.steps,
                               cfg.labels.plan_max_age_s)
        if plans is None:
            continue
        for k, plan in zip(sel.tolist(), plans, strict=True):
            out[k] = plan if np.isfinite(plan[:, 0]).any() else None
    return out


def truth_positions(data: TrainingData, rows: np.ndarray, steps: int) -> np.ndarray:
    current = data.features["history"]["history_xy"][rows, -1][:, None, :]
    return np.concatenate([current, data.future_xy[rows, :steps]], axis=1)


def tune_cost_weights(cfg: JobConfig, models: dict[str, PredictionModel], data: TrainingData, geom: LaneGeometry,
                      progress: Progress = _noop, logs: list[DriveLog] | None = None) -> dict[str, Any]:
    """θ for the area from held-in rows with a full cost-horizon future; the report says what was
    learned, from how much, what was dropped and how tuned, default and uniform θ rank the truth.
    `logs` (aligned with data.log_index) supply the ego's plans for the collision term."""
    reason = skip_reason(data)
    if reason is not None:
        return {"skipped": reason}
    gen, auto = cfg.generation, cfg.autotune
    steps = gen.cost_steps
    if data.future_xy.shape[1] < steps:
        return {"skipped": f"labels reach {data.future_xy.shape[1]} steps, the cost horizon needs {steps}"}
    ok = (data.features["history"]["type"] == VEHICLE) & data.future_valid[:, :steps].all(axis=1)
    rows = np.flatnonzero(ok)
    if len(rows) == 0:
        return {"skipped": f"no vehicle row has a full {gen.cost_horizon_s} s future"}
    rng = np.random.default_rng(auto.seed)
    if len(rows) > auto.max_datums:
        rows = np.sort(rng.choice(rows, auto.max_datums, replace=False))
    t0 = time.perf_counter()
    inputs = row_inputs(data, rows, geom, cfg, _priors(models, data))
    truth = truth_positions(data, rows, steps)
    groups = data.groups()[rows]
    plans = ego_plans(data, rows, logs, cfg)
    datums = [Datum(s, i, truth[k], int(groups[k]), plans[k]) for k, (s, i) in enumerate(inputs)]
    progress(0.3, {"datums": len(datums)})
    td = tuning_data(datums, gen, auto)
    if len(td) == 0:
        return {"skipped": "every datum was dropped", "dropped": td.dropped}
    progress(0.7, {"datums": len(td)})
    train, held = _split(td, auto.validation_fraction, rng)
    try:
        tuned = tune(train, held, auto)
    except TuningError as e:
        return {"skipped": str(e), "dropped": td.dropped}
    judged = held if held is not None else train
    baselines = {}
    for name, w in (("apollo", APOLLO_DEFAULT), ("uniform", UNIFORM)):
        direction = w.as_array() / w.as_array().sum()
        temperature = fit_temperature(judged, direction)
        baselines[name] = {"theta": w.as_dict(), "temperature": temperature,
                           "rank_first": rank_first(judged, direction),
                           "validation_distance_m": round(selection_distance(judged, temperature * direction), 4)}
    progress(1.0, {"datums": len(td)})
    return {**tuned.as_dict(), "datums": {"used": len(td), "train": len(train),
                                          "validation": 0 if held is None else len(held)},
            "dropped": td.dropped, "rank_first": rank_first(judged, tuned.direction),
            "rank_first_on": "validation logs" if held is not None else "training logs (a single log)",
            "baselines": baselines, "cost_horizon_s": gen.cost_horizon_s,
            "seconds": round(time.perf_counter() - t0, 2)}


def _split(td: TuningData, fraction: float, rng: np.random.Generator) -> tuple[TuningData, TuningData | None]:
    logs = np.unique(td.group)
    n_val = int(round(fraction * len(logs)))
    if len(logs) < 2 or n_val == 0:
        return td, None
    val = rng.choice(logs, min(n_val, len(logs) - 1), replace=False)
    is_val = np.isin(td.group, val)
    return td.take(np.flatnonzero(~is_val)), td.take(np.flatnonzero(is_val))


def weights_from_tuning(tuning: dict[str, Any]) -> dict[str, CostWeights]:
    """The θ of each generation row, each at the temperature fitted for it in the tune stage."""
    out = {"tuned": CostWeights(**tuning["weights"])}
    for name, b in tuning.get("baselines", {}).items():
        w = CostWeights(**b["theta"])
        out[name] = CostWeights.from_array(b["temperature"] * w.as_array() / w.as_array().sum())
    return out


def evaluate_generation(cfg: JobConfig, models: dict[str, PredictionModel], data: TrainingData, geom: LaneGeometry,
                        weights: dict[str, CostWeights], progress: Progress = _noop,
                        logs: list[DriveLog] | None = None) -> dict[str, Any]:
    """ADE/FDE of the most probable generated trajectory of every vehicle row, per θ, in the same
    format as the direct models; candidates are generated once per row and ranked under each θ."""
    reason = skip_reason(data)
    if reason is not None:
        return {GENERATION_ROWS[name]: {"skipped": reason} for name in weights}
    rows = np.flatnonzero(data.features["history"]["type"] == VEHICLE)
    steps = min(int(round(max(cfg.evaluation.horizons_s) / cfg.annotate.step_s)), data.future_xy.shape[1],
                cfg.generation.steps)
    t0 = time.perf_counter()
    priors = _priors(models, data)
    inputs = row_inputs(data, rows, geom, cfg, priors)
    plans = ego_plans(data, rows, logs, cfg)
    best = {name: np.zeros((len(rows), steps, 2)) for name in weights}
    top_k = cfg.generation.top_k
    for a in range(0, len(inputs), GENERATION_BATCH):
        chunk = inputs[a: a + GENERATION_BATCH]
        batch = candidates_batch([st for st, _ in chunk], [its for _, its in chunk], cfg.generation,
                                 plans[a: a + GENERATION_BATCH], full=False)
        for k, cands in enumerate(batch, start=a):
            for name, w in weights.items():
                best[name][k] = posterior(cands, w, top_k).best[:steps]
        progress(a / max(len(rows), 1), {"generated": a})
    seconds = time.perf_counter() - t0
    hist = data.features["history"]
    behaviour = None if data.labels is None else data.labels.get("behaviour")
    out = {}
    for name, pred in best.items():
        res = evaluate_predictions(pred, data.future_xy[rows], data.future_valid[rows], hist["type"][rows],
                                   hist["history_xy"][rows, -1], cfg.evaluation,
                                   None if behaviour is None else behaviour[rows]).as_dict()
        res.update({"windows": int(len(rows)), "predict_seconds": round(seconds, 3),
                    "theta": weights[name].as_dict(),
                    "priors": {n: ("model" if p is not None else "uniform") for n, p in priors.items()}})
        out[GENERATION_ROWS[name]] = res
    return out
