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


def efficiency(train: TuningData, held: TuningData, test: TuningData, dims: list[int], step: float = 0.05,
               regenerate_s: float = 0.0) -> dict:
    """Grid, TPE and Siamese on the same tuning data. `held` scores every evaluation (the issue's
    protocol: that is where "the best ADE found" is measured); `test`, logs none of them saw, says
    whether what each found holds up. `regenerate_s` is what one evaluation would cost if it generated
    the validation candidates again (a person re-running the pipeline per θ); the measured seconds
    below reuse them."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    runs: dict[str, list[tuple[float, float, np.ndarray]]] = {}  # method -> [(elapsed s, ADE, θ)]
    t0 = time.perf_counter()
    runs["grid"] = [(time.perf_counter() - t0, selection_distance(held, th), th) for th in simplex_grid(dims, step)]

    t0 = time.perf_counter()
    trials: list[tuple[float, float, np.ndarray]] = []

    def objective(trial) -> float:  # noqa: ANN001 - optuna's Trial
        raw = np.array([trial.suggest_float(f"w{i}", 1e-3, 1.0) for i in range(len(dims))])
        theta = np.zeros(3)
        theta[dims] = raw / raw.sum()
        ade = selection_distance(held, theta)
        trials.append((time.perf_counter() - t0, ade, theta))
        return ade

    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=0))
    study.optimize(objective, n_trials=len(runs["grid"]))
    runs["tpe"] = trials

    t0 = time.perf_counter()
    tuned = tune(train, held, CFG.autotune)
    elapsed = time.perf_counter() - t0
    # Each margin's θ is one full evaluation (that is how the margin is chosen).
    runs["siamese"] = [(elapsed, m["validation_distance_m"], np.array(list(m["theta"].values())))
                       for m in tuned.margins_tried]
    best = min(ade for r in runs.values() for _, ade, _ in r)
    out = {"best_ade_m": best, "dims": dims, "regenerate_seconds_per_evaluation": round(regenerate_s, 2),
           "validation_datums": len(held), "test_datums": len(test), "methods": {}}
    for name, evals in runs.items():
        ades = np.array([a for _, a, _ in evals])
        running = np.minimum.accumulate(ades)
        chosen = evals[int(np.argmin(ades))][2]
        row = {"evaluations": len(evals), "best_ade_m": float(running[-1]), "theta": chosen.round(3).tolist(),
               "test_ade_m": selection_distance(test, chosen), "seconds_total": round(evals[-1][0], 3)}
        for pct in (2, 5):
            hit = np.flatnonzero(running <= (1 + pct / 100) * best)
            row[f"evaluations_to_{pct}pct"] = int(hit[0]) + 1 if len(hit) else None
        hit2 = row["evaluations_to_2pct"]
        row["seconds_to_2pct"] = round(evals[hit2 - 1][0], 3) if hit2 else None
        row["regenerating_seconds_to_2pct"] = round(hit2 * regenerate_s + (elapsed if name == "siamese" else 0), 1) \
            if hit2 else None
        out["methods"][name] = row
    return out


def ngsim(area: str, tmp: Path, step: float) -> dict:
    t0 = time.perf_counter()
    rows = area_rows(area, tmp, CFG)
    built = time.perf_counter() - t0
    gen = CFG.generation
    t0 = time.perf_counter()
    report = tune_cost_weights(CFG, {}, rows.train, rows.geom)
    tune_s = time.perf_counter() - t0
    if "skipped" in report:
        return {"area": area, "skipped": f"the tune stage skipped: {report['skipped']}"}
    metrics = evaluate_generation(CFG, {}, rows.held_out, rows.geom, weights_from_tuning(report))
    metrics["constant_velocity"] = evaluate_models(CFG, build_models(CFG), rows.held_out)["constant_velocity"]

    # Efficiency on the same area: the tune stage's datums, split by log as it splits them; the test
    # split is the held-out logs the table above is measured on.
    def datums(data, limit: int) -> tuple[TuningData, float]:  # noqa: ANN001 - TrainingData
        steps = gen.cost_steps
        ok = (data.features["history"]["type"] == 0) & data.future_valid[:, :steps].all(axis=1)
        sel = np.flatnonzero(ok)
        rng = np.random.default_rng(CFG.autotune.seed)
        if len(sel) > limit:
            sel = np.sort(rng.choice(sel, limit, replace=False))
        t0 = time.perf_counter()
        inputs = row_inputs(data, sel, rows.geom, CFG, {"junction_exit": None, "lane_sequence": None})
        truth = truth_positions(data, sel, steps)
        groups = data.groups()[sel]
        td = tuning_data([Datum(s, i, truth[k], int(groups[k])) for k, (s, i) in enumerate(inputs)], gen,
                         CFG.autotune)
        return td, time.perf_counter() - t0

    td, _ = datums(rows.train, CFG.autotune.max_datums)
    test, _ = datums(rows.held_out, CFG.autotune.max_datums)
    logs = np.unique(td.group)
    val = np.isin(td.group, logs[: max(1, len(logs) // 5)])
    if len(logs) < 2 or not val.any() or val.all():
        return {"area": area, "skipped": f"{len(td)} datums on {len(logs)} logs: too few to split by log"}
    held = td.take(np.flatnonzero(val))
    # What one evaluation costs when it generates the validation candidates again.
    val_rows = np.flatnonzero(np.isin(rows.train.groups(), np.unique(held.group)))
    _, regenerate_s = datums(rows.train.take(val_rows), CFG.autotune.max_datums)
    eff = efficiency(td.take(np.flatnonzero(~val)), held, test, [0, 1], step, regenerate_s)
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
        print(f"validation {eff['validation_datums']} datums, test {eff['test_datums']}; one evaluation that "
              f"regenerates the validation candidates takes {eff['regenerate_seconds_per_evaluation']} s")
        print("| method | evaluations run | best validation ADE (m) | evaluations to within 2 % / 5 % | "
              "seconds to 2 % (cached / regenerating) | θ chosen | test ADE of that θ (m) |")
        print("|---|---|---|---|---|---|---|")
        for name, m in eff["methods"].items():
            print(f"| {name} | {m['evaluations']} | {m['best_ade_m']:.4f} | {m['evaluations_to_2pct']} / "
                  f"{m['evaluations_to_5pct']} | {m['seconds_to_2pct']} / {m['regenerating_seconds_to_2pct']} | "
                  f"{m['theta']} | {m['test_ade_m']:.4f} |")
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
    ap.add_argument("--grid-step", type=float, default=0.05, help="grid search resolution on the simplex")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    print(f"machine: {describe()}", flush=True)
    result = {"machine": describe(), "recovery": recovery(args.drivers), "efficiency": {}, "ngsim": []}
    td = planted_data(PLANTED["comfort"], 200, args.drivers)
    train, held, test = (td.take(np.flatnonzero(m)) for m in (td.group >= 2, td.group == 0, td.group == 1))
    result["efficiency"]["planted θ* comfort (3 weights)"] = efficiency(train, held, test, [0, 1, 2], args.grid_step)
    with tempfile.TemporaryDirectory() as tmp:
        for area in [a for a in args.areas.split(",") if a]:
            r = ngsim(area, Path(tmp), args.grid_step)
            if "skipped" in r:
                print(f"{area}: skipped, {r['skipped']}", flush=True)
                continue
            result["ngsim"].append(r)
            result["efficiency"][f"NGSIM {area} (acc, cent: no ego plans)"] = r["efficiency"]
    print_tables(result)
    if args.out:
        args.out.write_text(json.dumps(result, indent=1, default=str))


if __name__ == "__main__":
    sys.exit(main())
