"""Auto-tuning of the trajectory cost weights θ, measured honestly (docs/benchmarks.md, "Auto-tuning").

    .venv/bin/python bench/autotune.py [--drivers 600] [--areas lanker2,lanker1] [--out autotune.json]

1. Planted-weight recovery: simulated drivers choose by a known θ* plus noise (core.sim.planted); the
   Siamese tuner must find θ* again (cosine) and rank the truth first among the candidates.
2. Efficiency, in one run: manual tuning modelled as grid search over θ on the simplex (step 0.05), Optuna
   TPE, and the Siamese tuner. A full evaluation ranks every validation datum's candidates under θ and
   measures the mean distance of the winner from the truth over the cost horizon (ADE there); the
   candidates do not depend on θ and are generated once, beforehand, for all three. Reported: the best
   ADE each found, and the evaluations and wall time each needed to come within 2 % of the best ADE
   any of them found.
3. Real data (NGSIM): tuned θ against Apollo's defaults and uniform θ, ADE/FDE at 3 s and 8 s of the
   intention + generation pipeline on held-out logs (uniform intention priors: no models are trained
   here; the job report has the rows with the trained exit and lane-sequence models).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from area_rows import area_rows  # noqa: E402
from machine import describe  # noqa: E402

from core.pipeline.config import job_config  # noqa: E402
from core.pipeline.indirect import (  # noqa: E402
    evaluate_generation,
    row_inputs,
    truth_positions,
    tune_cost_weights,
    weights_from_tuning,
)
from core.pipeline.steps import build_models, evaluate_models  # noqa: E402
from core.sim.planted import PlantedConfig, planted_drivers, planted_geometry  # noqa: E402
from core.trajectory.cost import CostWeights  # noqa: E402
from core.tuning.dataset import Datum, TuningData, tuning_data  # noqa: E402
from core.tuning.siamese import rank_first, selection_distance, tune  # noqa: E402

CFG = job_config(["constant_velocity"], None)
PLANTED = {"comfort": CostWeights(0.6, 0.3, 0.1), "curves": CostWeights(0.15, 0.7, 0.15),
           "balanced": CostWeights(0.45, 0.45, 0.1)}


def split(td: TuningData, val_group: int = 0) -> tuple[TuningData, TuningData]:
    return td.take(np.flatnonzero(td.group != val_group)), td.take(np.flatnonzero(td.group == val_group))


def planted_data(star: CostWeights, seed: int, drivers: int) -> TuningData:
    data = planted_drivers(star, seed, PlantedConfig(drivers=drivers), CFG.generation, planted_geometry())
    return tuning_data([Datum(d.state, d.intentions, d.truth_xy, i % 5, d.ego_plan) for i, d in enumerate(data)],
                       CFG.generation, CFG.autotune)


def recovery(drivers: int) -> list[dict]:
    out = []
    for k, (name, star) in enumerate(PLANTED.items()):
        train, held = split(planted_data(star, 100 + k, drivers))
        tuned = tune(train, held, CFG.autotune)
        s = star.as_array() / star.as_array().sum()
        out.append({"theta_star": name, "theta_star_value": s.round(3).tolist(),
                    "theta_hat": tuned.direction.round(3).tolist(),
                    "cosine": float(tuned.direction @ s / np.linalg.norm(tuned.direction) / np.linalg.norm(s)),
                    "rank_first_tuned": rank_first(held, tuned.direction), "rank_first_theta_star": rank_first(held, s),
                    "margin": tuned.margin, "datums": len(train) + len(held), "dropped": train.dropped})
    return out


def simplex_grid(dims: list[int], step: float = 0.05) -> list[np.ndarray]:
    n = int(round(1 / step))
    points = []
    for combo in itertools.product(range(n + 1), repeat=len(dims) - 1):
        if sum(combo) <= n:
            theta = np.zeros(3)
            theta[dims] = np.array([*combo, n - sum(combo)]) / n
            points.append(theta)
    return points


def efficiency(train: TuningData, held: TuningData, dims: list[int]) -> dict:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    runs: dict[str, list[tuple[float, float]]] = {}  # method -> [(elapsed s, ADE)] per evaluation
    t0 = time.perf_counter()
    grid = []
    for theta in simplex_grid(dims):
        grid.append((time.perf_counter() - t0, selection_distance(held, theta)))
    runs["grid"] = grid

    t0 = time.perf_counter()
    trials: list[tuple[float, float]] = []

    def objective(trial) -> float:  # noqa: ANN001 - optuna's Trial
        raw = np.array([trial.suggest_float(f"w{i}", 1e-3, 1.0) for i in range(len(dims))])
        theta = np.zeros(3)
        theta[dims] = raw / raw.sum()
        ade = selection_distance(held, theta)
        trials.append((time.perf_counter() - t0, ade))
        return ade

    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=0))
    study.optimize(objective, n_trials=len(grid))
    runs["tpe"] = trials

    t0 = time.perf_counter()
    tuned = tune(train, held, CFG.autotune)
    elapsed = time.perf_counter() - t0
    # Each margin's θ is one full evaluation (that is how the margin is chosen).
    runs["siamese"] = [(elapsed, m["validation_distance_m"]) for m in tuned.margins_tried]
    best = min(ade for r in runs.values() for _, ade in r)
    out = {"best_ade_m": best, "dims": dims, "methods": {}}
    for name, evals in runs.items():
        running = np.minimum.accumulate([a for _, a in evals])
        hit = np.flatnonzero(running <= 1.02 * best)
        out["methods"][name] = {
            "evaluations": len(evals), "best_ade_m": float(running[-1]),
            "evaluations_to_2pct": int(hit[0]) + 1 if len(hit) else None,
            "seconds_to_2pct": round(evals[int(hit[0])][0], 3) if len(hit) else None,
            "seconds_total": round(evals[-1][0], 3)}
    out["methods"]["siamese"]["theta"] = tuned.direction.round(3).tolist()
    return out


def ngsim(area: str, tmp: Path) -> dict:
    t0 = time.perf_counter()
    rows = area_rows(area, tmp, CFG)
    built = time.perf_counter() - t0
    gen = CFG.generation
    t0 = time.perf_counter()
    report = tune_cost_weights(CFG, {}, rows.train, rows.geom)
    tune_s = time.perf_counter() - t0
    metrics = evaluate_generation(CFG, {}, rows.held_out, rows.geom, weights_from_tuning(report))
    metrics["constant_velocity"] = evaluate_models(CFG, build_models(CFG), rows.held_out)["constant_velocity"]

    # Efficiency on the same area: the tune stage's own datums, split by log as it splits them.
    data = rows.train
    steps = gen.cost_steps
    ok = (data.features["history"]["type"] == 0) & data.future_valid[:, :steps].all(axis=1)
    sel = np.flatnonzero(ok)
    rng = np.random.default_rng(CFG.autotune.seed)
    if len(sel) > CFG.autotune.max_datums:
        sel = np.sort(rng.choice(sel, CFG.autotune.max_datums, replace=False))
    t0 = time.perf_counter()
    inputs = row_inputs(data, sel, rows.geom, CFG, {"junction_exit": None, "lane_sequence": None})
    truth = truth_positions(data, sel, steps)
    td = tuning_data([Datum(s, i, truth[k], int(data.groups()[sel][k])) for k, (s, i) in enumerate(inputs)], gen,
                     CFG.autotune)
    generation_s = time.perf_counter() - t0
    logs = np.unique(td.group)
    val = np.isin(td.group, logs[: max(1, len(logs) // 5)])
    eff = efficiency(td.take(np.flatnonzero(~val)), td.take(np.flatnonzero(val)), [0, 1])
    eff["candidate_generation_seconds"] = round(generation_s, 2)
    return {"area": area, "rows_seconds": round(built, 1), "tune_seconds": round(tune_s, 2),
            "held_out_logs": rows.held_out_logs, "tuning": report, "efficiency": eff,
            "metrics": {name: {"overall": m["overall"], "moving": m.get("moving")} for name, m in metrics.items()}}


def print_tables(result: dict) -> None:
    print("\n## Planted-weight recovery")
    print("| θ* | θ* (acc, cent, coll) | θ̂ | cosine | truth ranked first (θ̂ / θ*) | margin |")
    print("|---|---|---|---|---|---|")
    for r in result["recovery"]:
        print(f"| {r['theta_star']} | {r['theta_star_value']} | {r['theta_hat']} | {r['cosine']:.3f} | "
              f"{r['rank_first_tuned']:.1%} / {r['rank_first_theta_star']:.1%} | {r['margin']} |")
    for key, eff in result["efficiency"].items():
        print(f"\n## Efficiency: {key} (best ADE found {eff['best_ade_m']:.4f} m)")
        print("| method | evaluations run | best ADE (m) | evaluations to within 2 % | seconds to within 2 % |")
        print("|---|---|---|---|---|")
        for name, m in eff["methods"].items():
            print(f"| {name} | {m['evaluations']} | {m['best_ade_m']:.4f} | {m['evaluations_to_2pct']} | "
                  f"{m['seconds_to_2pct']} |")
    for area in result["ngsim"]:
        print(f"\n## {area['area']}: intention + generation on held-out logs {area['held_out_logs']}")
        t = area["tuning"]
        print(f"tuned θ {t.get('theta')} temperature {t.get('temperature')} margin {t.get('margin')} "
              f"from {t.get('datums')} datums; dropped {t.get('dropped')}")
        print("| rows | 3 s ADE / FDE (N) | 8 s ADE / FDE (N) | moving 3 s ADE / FDE |")
        print("|---|---|---|---|")
        for name, m in area["metrics"].items():
            by = {o["horizon_s"]: o for o in m["overall"]}
            mv = {o["horizon_s"]: o for o in (m.get("moving") or [])}
            cells = [f"{by[h]['ade_m']:.3f} / {by[h]['fde_m']:.3f} ({by[h]['count']})" if h in by else "-"
                     for h in (3.0, 8.0)]
            mov = f"{mv[3.0]['ade_m']:.3f} / {mv[3.0]['fde_m']:.3f}" if 3.0 in mv else "-"
            print(f"| {name} | {cells[0]} | {cells[1]} | {mov} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--drivers", type=int, default=600)
    ap.add_argument("--areas", default="lanker2,lanker1")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    print(f"machine: {describe()}", flush=True)
    result = {"machine": describe(), "recovery": recovery(args.drivers), "efficiency": {}, "ngsim": []}
    train, held = split(planted_data(PLANTED["comfort"], 200, args.drivers))
    result["efficiency"]["planted θ* comfort (3 weights)"] = efficiency(train, held, [0, 1, 2])
    with tempfile.TemporaryDirectory() as tmp:
        for area in [a for a in args.areas.split(",") if a]:
            r = ngsim(area, Path(tmp))
            result["ngsim"].append(r)
            result["efficiency"][f"NGSIM {area} (acc, cent: no ego plans)"] = r["efficiency"]
    print_tables(result)
    if args.out:
        args.out.write_text(json.dumps(result, indent=1, default=str))


if __name__ == "__main__":
    sys.exit(main())
