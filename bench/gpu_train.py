"""Training throughput of the semantic map + LSTM (`--model semantic_lstm`, the default) or of the scene
model (`--model scene`): `--steps` optimiser steps at batch `--batch` on CUDA with bf16 autocast (and
channels_last for the CNN; CPU in fp32 where there is no GPU), fed by the real data loader — rasters
rendered per sample from the cached static layer, or the scene model's neighbour and polyline inputs
built per batch from the selection, in DataLoader workers.

Prints training samples/s, the loader's own samples/s (iterated alone, no model) and peak GPU memory.
The data is a simulated area (core.sim) built in-process, so the script needs nothing but the code.

    .venv/bin/python bench/gpu_train.py                       # 200 steps, 224 px, batch 128, CUDA if any
    .venv/bin/python bench/gpu_train.py --steps 2 --batch 4 --px 64 --width-mult 0.25 --device cpu  # smoke
    .venv/bin/python bench/gpu_train.py --model scene --batch 256 --device cpu --workers 0
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, RandomSampler

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.features.annotate import annotate_tracks  # noqa: E402
from core.features.history import extract_history  # noqa: E402
from core.logs.contract import Topics  # noqa: E402
from core.logs.reader import read_log  # noqa: E402
from core.logs.tracks import tracks_from_log  # noqa: E402
from core.maps.io import load_map  # noqa: E402
from core.models.inputs import to_obstacle_points  # noqa: E402
from core.models.lstm.model import SemanticLSTMModel, TrajectoryDataset  # noqa: E402
from core.models.neural.training import pick_device, to_device  # noqa: E402
from core.models.scene.model import SceneDataset, SceneModel, rows_of  # noqa: E402
from core.pipeline.config import JobConfig  # noqa: E402
from core.pipeline.steps import windows_for  # noqa: E402
from core.raster import RasterConfig, render_static_layer  # noqa: E402
from core.raster.source import SceneRasterSource  # noqa: E402
from core.sim import generate_demo_area  # noqa: E402


def _windows(logs: int, duration_s: float, tmp: Path):  # noqa: ANN202
    area = generate_demo_area(tmp, n_logs=logs, duration_s=duration_s, encoding="protobuf")
    graph = load_map(Path(area["map"]).read_bytes())
    tracks = [tracks_from_log(read_log(Path(p), Topics())) for p in area["logs"]]
    cfg = JobConfig()
    hist = [extract_history(f"log{i}", t, cfg.history) for i, t in enumerate(tracks)]
    labels = [annotate_tracks(f"log{i}", t, cfg.annotate) for i, t in enumerate(tracks)]
    data, _ = windows_for(hist, labels, cfg, training=True)
    keep = np.flatnonzero(data.future_valid[:, 0] & data.features["history"]["history_valid"][:, -1])
    return data, keep, graph, tracks


def build_dataset(logs: int, duration_s: float, px: int, tmp: Path) -> TrajectoryDataset:
    data, keep, graph, tracks = _windows(logs, duration_s, tmp)
    raster_cfg = RasterConfig(output_px=px)
    data.rasters = SceneRasterSource(render_static_layer(graph, raster_cfg), raster_cfg, tracks)
    return TrajectoryDataset(data.take(keep), 30, data.rasters)


def build_scene_dataset(logs: int, duration_s: float, tmp: Path, model: SceneModel) -> SceneDataset:
    data, keep, graph, _ = _windows(logs, duration_s, tmp)
    sub = data.take(keep)
    rows = rows_of(sub.with_map(graph), model.config)
    target = to_obstacle_points(sub.future_xy[:, :30], rows.origin, rows.heading).astype(np.float32)
    return SceneDataset(rows, target, sub.future_valid[:, :30].copy())


def loader(ds: TrajectoryDataset, batch: int, workers: int, pin: bool) -> DataLoader:
    return DataLoader(ds, batch_size=batch, sampler=RandomSampler(ds, replacement=True, num_samples=10**9),
                      collate_fn=lambda b: b, num_workers=workers, pin_memory=pin,
                      persistent_workers=workers > 0, prefetch_factor=4 if workers else None)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--model", default="semantic_lstm", choices=["semantic_lstm", "scene"])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--warmup", type=int, default=10, help="steps before the clock starts")
    p.add_argument("--batch", type=int, default=128)
    p.add_argument("--px", type=int, default=224)
    p.add_argument("--width-mult", type=float, default=1.0)
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"])
    p.add_argument("--workers", type=int, default=min(12, os.cpu_count() or 1))
    p.add_argument("--logs", type=int, default=2)
    p.add_argument("--duration-s", type=float, default=60.0)
    p.add_argument("--json", type=Path, help="also write the figures here")
    args = p.parse_args()
    device = pick_device(args.device)
    with tempfile.TemporaryDirectory() as tmp:
        raster = args.model == "semantic_lstm"
        if raster:
            ds = build_dataset(args.logs, args.duration_s, args.px, Path(tmp))
            model = SemanticLSTMModel.from_overrides({"raster_px": args.px, "width_mult": args.width_mult})
            net = model.net.to(device).to(memory_format=torch.channels_last)
        else:
            model = SceneModel.from_overrides({"batch_size": args.batch})
            ds = build_scene_dataset(args.logs, args.duration_s, Path(tmp), model)
            net = model.net.to(device)
        opt = torch.optim.AdamW(net.parameters(), lr=1e-3)
        autocast = device.type == "cuda"
        warmup = min(args.warmup, max(args.steps - 1, 0))

        # The loader alone: how fast batches arrive when nothing consumes them.
        it = iter(loader(ds, args.batch, args.workers, device.type == "cuda"))
        next(it)
        n_loader = max(5, min(args.steps, 50))
        t0 = time.perf_counter()
        for _ in range(n_loader):
            next(it)
        loader_sps = n_loader * args.batch / (time.perf_counter() - t0)
        del it

        it = iter(loader(ds, args.batch, args.workers, device.type == "cuda"))
        if device.type == "cuda":
            torch.cuda.reset_peak_memory_stats()
        t0 = time.perf_counter()
        wait = 0.0
        for step in range(args.steps):
            if step == warmup:
                if device.type == "cuda":
                    torch.cuda.synchronize()
                t0, wait = time.perf_counter(), 0.0
            tw = time.perf_counter()
            batch = to_device(next(it), device, channels_last=raster)
            wait += time.perf_counter() - tw
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=autocast):
                loss, _ = model.loss(net, batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        if device.type == "cuda":
            torch.cuda.synchronize()
        elapsed = time.perf_counter() - t0
        timed = args.steps - warmup
        figures = {
            "device": torch.cuda.get_device_name() if device.type == "cuda" else f"cpu ({os.cpu_count()} cores)",
            "model": args.model, "px": args.px if raster else None, "batch": args.batch, "steps_timed": timed,
            "bf16": autocast,
            "train_samples_per_s": round(timed * args.batch / elapsed, 1),
            "loader_samples_per_s": round(loader_sps, 1), "loader_workers": args.workers,
            "share_of_step_waiting_for_data": round(wait / elapsed, 3),
            "peak_gpu_memory_gib": round(torch.cuda.max_memory_allocated() / 2**30, 2) if autocast else None,
            "final_loss": round(float(loss.detach()), 4), "dataset_samples": len(ds),
        }
    print(json.dumps(figures, indent=1))
    if args.json:
        args.json.write_text(json.dumps(figures))


if __name__ == "__main__":
    main()
