"""Leave-one-scene-out on ETH/UCY: the pedestrian model against constant velocity, ADE/FDE at 1 s and 3 s.

    .venv/bin/python bench/eth_ucy_loo.py [--data ../shared/data/eth-ucy] [--epochs 8]
        [--max-train-samples 12000] [--loss mse|distance] [--threads 1] [--seed 0]
        [--validation-fraction 0] [--json out.json]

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
from core.importers.eth_ucy import import_eth_ucy
from core.models.pedestrian.model import PedestrianConfig, PedestrianModel

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared/data/eth-ucy"


def cells(fold: FoldResult, which: str = "metrics") -> list[str]:
    out = []
    for name in (PedestrianModel.name, BASELINE):
        for m in getattr(fold, which)[name]:
            out.append("—" if m.ade_m is None else f"{m.ade_m:.3f} / {m.fde_m:.3f}")
    counts = [str(m.count) for m in getattr(fold, which)[BASELINE]]
    return counts + out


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
    parser.add_argument("--json", type=Path, default=None, help="also write the folds here")
    args = parser.parse_args()
    files = sorted(args.data.glob("*.txt"))
    if not files:
        raise SystemExit(f"no ETH/UCY scenes under {args.data}")
    torch.set_num_threads(args.threads)
    config = PedestrianConfig(epochs=args.epochs, max_train_samples=args.max_train_samples,
                              batch_size=args.batch_size, learning_rate=args.learning_rate, loss=args.loss,
                              validation_fraction=args.validation_fraction, seed=args.seed, device=args.device,
                              patience=max(4, args.epochs))
    print(f"machine: {describe()}; torch {torch.__version__}, {torch.get_num_threads()} thread(s)")
    print(f"config: {json.dumps(dataclasses.asdict(config))}")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        imported = import_eth_ucy(files, tmp)
        scenes = [scene_tables(s.log_path) for s in imported]
    print(f"import + features: {time.perf_counter() - t0:.1f} s, "
          f"{sum(s.n_samples for s in imported)} samples in {len(imported)} scenes")
    header = ("| held-out scene | train windows | N 1 s | N 3 s | ped 1 s ADE / FDE | ped 3 s ADE / FDE "
              "| CV 1 s ADE / FDE | CV 3 s ADE / FDE | fold s |")

    def report(fold: FoldResult) -> None:
        print(f"| {fold.scene} | {fold.fit['samples']} | " + " | ".join(cells(fold)) + f" | {fold.seconds:.0f} |",
              flush=True)

    print(header)
    print("|---" * (header.count("|") - 1) + "|")
    folds = leave_one_scene_out(scenes, lambda: PedestrianModel(config), report=report)
    print("\nwindows at annotated instants only (no interpolated future in the current state):")
    print(header.replace(" fold s |", ""))
    print("|---" * (header.count("|") - 2) + "|")
    for fold in folds:
        print(f"| {fold.scene} | {fold.fit['samples']} | " + " | ".join(cells(fold, "annotated")) + " |")
    for which in ("metrics", "annotated"):
        print(f"\nmean over scenes ({which}): " + ", ".join(
            f"{name} {h:.0f} s ADE {sum(getattr(f, which)[name][i].ade_m for f in folds) / len(folds):.3f}"
            for name in (PedestrianModel.name, BASELINE) for i, h in enumerate(ProtocolConfig().horizons_s)))
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    if args.json is not None:
        args.json.write_text(json.dumps([{"scene": f.scene, "seconds": f.seconds, "fit": f.fit,
                                          "metrics": {k: [m.as_dict() for m in v] for k, v in f.metrics.items()},
                                          "annotated": {k: [m.as_dict() for m in v] for k, v in f.annotated.items()}}
                                         for f in folds], indent=1))


if __name__ == "__main__":
    main()
