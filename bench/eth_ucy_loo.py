"""Leave-one-scene-out on ETH/UCY: the pedestrian model (or the scene model) against constant velocity,
ADE/FDE at 1 s and 3 s.

    .venv/bin/python bench/eth_ucy_loo.py [--data ../shared/data/eth-ucy] [--epochs 8]
        [--max-train-samples 12000] [--loss mse|distance] [--threads 1] [--seed 0]
        [--validation-fraction 0] [--json out.json]
    .venv/bin/python bench/eth_ucy_loo.py --model scene [--protocol literature]

`--model scene` trains the scene model's pedestrian variant (neighbours of every type; ETH/UCY has no
map) and adds the multi-modal figures. `--protocol literature` is the field's: 8 observed and 12
predicted points at 0.4 s (a 3.2 s history, sampled here at 0.1 s, and 4.8 s scored at every 0.4 s),
k = 1 and k = 20 (the scene model then predicts 20 modes).

Imports every scene (core.importers.eth_ucy) into a temporary directory, builds the product's feature
tables (core.evaluation.pedestrian_protocol.scene_tables), then for each scene trains the model on the
other four (every 2nd sample with at least 2 valid history points) and scores it and constant velocity
on the held-out scene's windows (core.evaluation.metrics.select_windows, stride 10), also on the subset
of windows at annotated instants. Ours is 2 s history / 3 s future at 0.1 s, not ETH/UCY's usual
3.2 s / 4.8 s at 0.4 s. Figures go to docs/pedestrian.md with the machine printed here.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import torch
from machine import describe

from core.evaluation.pedestrian_protocol import (
    BASELINE,
    FoldResult,
    ProtocolConfig,
    leave_one_scene_out,
    scene_tables,
)
from core.features.annotate import AnnotateConfig
from core.features.history import HistoryConfig
from core.importers.eth_ucy import import_eth_ucy
from core.models.pedestrian.model import PedestrianConfig, PedestrianModel
from core.models.scene.config import SceneConfig
from core.models.scene.model import SceneModel

# The field's protocol: 8 observed / 12 predicted at 0.4 s, best of 20.
LITERATURE = {"history_steps": 32, "horizon_s": 4.8, "score_every_steps": 4, "modes": 20}

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared/data/eth-ucy"


def cells(fold: FoldResult, model: str, which: str = "metrics", ks: tuple[int, ...] = ()) -> list[str]:
    out = []
    for name in (model, BASELINE):
        for m in getattr(fold, which)[name]:
            out.append("—" if m.ade_m is None else f"{m.ade_m:.3f} / {m.fde_m:.3f}")
    counts = [str(m.count) for m in getattr(fold, which)[BASELINE]]
    best = [f"{m.multimodal[k]['min_ade_m']:.3f} / {m.multimodal[k]['min_fde_m']:.3f}" if m.count else "—"
            for k in ks for m in getattr(fold, which)[model]]
    return counts + out + best


def _mean_best(folds: list[FoldResult], which: str, model: str, horizon: int, k: int) -> float:
    return sum(getattr(f, which)[model][horizon].multimodal[k]["min_ade_m"] for f in folds) / len(folds)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--epochs", type=int, default=8)
    parser.add_argument("--max-train-samples", type=int, default=12000, help="per epoch, a fresh seeded subset")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--learning-rate", type=float, default=PedestrianConfig.learning_rate)
    parser.add_argument("--loss", choices=("mse", "distance"), default=PedestrianConfig.loss)
    parser.add_argument("--validation-fraction", type=float, default=0.0,
                        help="of the training scenes, held out for early stopping (0: train on all four)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (the machine is shared)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--model", choices=("pedestrian", "scene"), default="pedestrian")
    parser.add_argument("--protocol", choices=("ours", "literature"), default="ours",
                        help="ours: 2 s / 3 s at 0.1 s; literature: 8 / 12 points at 0.4 s, k = 20")
    parser.add_argument("--json", type=Path, default=None, help="also write the folds here")
    args = parser.parse_args()
    files = sorted(args.data.glob("*.txt"))
    if not files:
        raise SystemExit(f"no ETH/UCY scenes under {args.data}")
    torch.set_num_threads(args.threads)
    lit = args.protocol == "literature"
    common = {"epochs": args.epochs, "max_train_samples": args.max_train_samples,
              "validation_fraction": args.validation_fraction, "seed": args.seed, "device": args.device,
              "patience": max(4, args.epochs)}
    if args.model == "pedestrian":
        config = PedestrianConfig(**common, batch_size=args.batch_size, learning_rate=args.learning_rate,
                                  loss=args.loss, steps=48 if lit else 30)
        make = lambda: PedestrianModel(config)  # noqa: E731
    else:
        config = SceneConfig(**common, steps=48 if lit else 30, modes=LITERATURE["modes"] if lit else 6)
        make = lambda: SceneModel(config)  # noqa: E731
    protocol = ProtocolConfig(horizons_s=(LITERATURE["horizon_s"],), score_every_steps=LITERATURE["score_every_steps"],
                              mode_counts=(1, LITERATURE["modes"])) if lit else ProtocolConfig()
    history = HistoryConfig(history_steps=LITERATURE["history_steps"]) if lit else HistoryConfig()
    labels = AnnotateConfig(horizon_s=max(protocol.horizons_s))
    print(f"machine: {describe()}; torch {torch.__version__}, {torch.get_num_threads()} thread(s)")
    print(f"model {args.model}, protocol {args.protocol}; config: {json.dumps(dataclasses.asdict(config))}")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        imported = import_eth_ucy(files, tmp)
        scenes = [scene_tables(s.log_path, history=history, annotate=labels) for s in imported]
    print(f"import + features: {time.perf_counter() - t0:.1f} s, "
          f"{sum(s.n_samples for s in imported)} samples in {len(imported)} scenes")
    k = [c for c in protocol.mode_counts if c > 1] if args.model == "scene" else []

    def columns(what: str) -> str:
        return "".join(f"| {what} {h:g} s " for h in protocol.horizons_s)

    header = ("| held-out scene | train windows " + columns("N") + columns(f"{args.model} ADE / FDE")
              + columns("CV ADE / FDE") + "".join(columns(f"{args.model} minADE{c} / minFDE{c}") for c in k)
              + "| fold s |")

    def report(fold: FoldResult) -> None:
        print(f"| {fold.scene} | {fold.fit['samples']} | " + " | ".join(cells(fold, args.model, ks=tuple(k)))
              + f" | {fold.seconds:.0f} |", flush=True)

    print(header)
    print("|---" * (header.count("|") - 1) + "|")
    folds = leave_one_scene_out(scenes, make, protocol, report=report)
    print("\nwindows at annotated instants only (no interpolated future in the current state):")
    print(header.replace(" fold s |", ""))
    print("|---" * (header.count("|") - 2) + "|")
    for fold in folds:
        row = cells(fold, args.model, "annotated", tuple(k))
        print(f"| {fold.scene} | {fold.fit['samples']} | " + " | ".join(row) + " |")
    for which in ("metrics", "annotated"):
        print(f"\nmean over scenes ({which}): " + ", ".join(
            f"{name} {h:g} s ADE {sum(getattr(f, which)[name][i].ade_m for f in folds) / len(folds):.3f}"
            for name in (args.model, BASELINE) for i, h in enumerate(protocol.horizons_s)))
        for c in k:
            print(f"  {args.model} minADE{c}: " + ", ".join(
                f"{h:g} s {_mean_best(folds, which, args.model, i, c):.3f}" for i, h in enumerate(protocol.horizons_s)))
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    if args.json is not None:
        args.json.write_text(json.dumps([{"scene": f.scene, "seconds": f.seconds, "fit": f.fit,
                                          "metrics": {k: [m.as_dict() for m in v] for k, v in f.metrics.items()},
                                          "annotated": {k: [m.as_dict() for m in v] for k, v in f.annotated.items()}}
                                         for f in folds], indent=1))


if __name__ == "__main__":
    main()
