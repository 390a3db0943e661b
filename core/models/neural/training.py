"""The one training loop every learned model uses: AdamW with a one-cycle LR schedule, early stopping on
a validation split (by log), seeded and reproducible on CPU; CUDA with bf16 autocast when available.

A model supplies its network, a batched dataset and a loss; the loop owns devices, schedules, progress
and the best-so-far weights.
"""

from __future__ import annotations

import io
import math
import os
import random
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn
from torch.utils.data import DataLoader, Dataset, Sampler

from core.errors import ConfigError
from core.models.neural.training_config import TrainingConfig

Batch = dict[str, torch.Tensor]
# loss_fn(module, batch) -> (mean loss over the batch's supervised elements, number of samples)
LossFn = Callable[[nn.Module, Batch], tuple[torch.Tensor, int]]
# progress(fraction done, counters) — the worker turns this into the job's progress and heartbeat
Progress = Callable[[float, dict[str, Any]], None]


class Checkpointer(Protocol):
    """Where fit keeps its state after every epoch (the worker: the blob store), so a redelivered or
    retried training task resumes at the next epoch instead of starting over."""

    def load(self) -> bytes | None: ...

    def save(self, data: bytes) -> None: ...


def training_fields(config: Any) -> TrainingConfig:
    """The TrainingConfig part of a model config that inherits from it."""
    names = {f for f in TrainingConfig.__dataclass_fields__}
    return TrainingConfig(**{k: v for k, v in asdict(config).items() if k in names})


@dataclass
class FitResult:
    state_dict: dict[str, torch.Tensor]
    history: list[dict[str, float]] = field(default_factory=list)
    best_epoch: int = 0
    best_val_loss: float | None = None
    stopped_early: bool = False
    seconds: float = 0.0
    train_samples_per_s: float = 0.0
    device: str = "cpu"
    samples: int = 0
    validation_samples: int = 0

    def report(self) -> dict[str, Any]:
        return {"epochs_run": len(self.history), "best_epoch": self.best_epoch, "best_val_loss": self.best_val_loss,
                "stopped_early": self.stopped_early, "train_seconds": round(self.seconds, 2),
                "train_samples_per_s": round(self.train_samples_per_s, 1), "device": self.device,
                "samples": self.samples, "validation_samples": self.validation_samples, "history": self.history}


def pick_device(requested: str) -> torch.device:
    if requested == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device 'cuda' requested but CUDA is not available on this worker", key="device")
    if requested == "cuda" or (requested == "auto" and torch.cuda.is_available()):
        return torch.device("cuda")
    return torch.device("cpu")


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def validation_split(groups: np.ndarray, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Row indices (train, validation), holding out whole groups (logs) so validation never shares a
    log with training. With a single group there is nothing to hold out: validation is empty."""
    uniq = np.unique(groups)
    n_val = int(math.floor(len(uniq) * fraction)) if fraction > 0 else 0
    if len(uniq) > 1 and fraction > 0:
        n_val = max(1, n_val)
    n_val = min(n_val, len(uniq) - 1)
    rng = np.random.default_rng(seed)
    val_groups = set(rng.permutation(uniq)[:n_val].tolist()) if n_val else set()
    is_val = np.array([g in val_groups for g in groups], dtype=bool)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


class _EpochSampler(Sampler[int]):
    """A seeded permutation per epoch, optionally capped to max_samples (a fresh subset every epoch)."""

    def __init__(self, indices: np.ndarray, seed: int, max_samples: int) -> None:
        self.indices, self.seed, self.max_samples, self.epoch = indices, seed, max_samples, 0

    def __len__(self) -> int:
        return min(len(self.indices), self.max_samples) if self.max_samples else len(self.indices)

    def __iter__(self) -> Iterator[int]:
        rng = np.random.default_rng([self.seed, self.epoch])
        order = self.indices[rng.permutation(len(self.indices))][: len(self)]
        return iter(order.tolist())


class BatchedDataset(Dataset):
    """A dataset whose __getitems__ builds a whole batch at once (vectorised numpy), as torch's
    DataLoader calls it when present; __getitem__ serves single rows for completeness."""

    def __len__(self) -> int:  # pragma: no cover - subclasses
        raise NotImplementedError

    def __getitems__(self, indices: list[int]) -> Batch:  # pragma: no cover - subclasses
        raise NotImplementedError

    def __getitem__(self, index: int) -> Batch:
        return {k: v[0] for k, v in self.__getitems__([index]).items()}


def _passthrough(batch: Batch) -> Batch:
    return batch


def loader_workers(cfg: TrainingConfig, device: torch.device) -> int:
    if cfg.loader_workers >= 0:
        return cfg.loader_workers
    return min(8, max((os.cpu_count() or 1) - 1, 0)) if device.type == "cuda" else 0


def make_loader(dataset: BatchedDataset, indices: np.ndarray, cfg: TrainingConfig, shuffle: bool,
                epoch_sampler: _EpochSampler | None = None, device: torch.device | None = None) -> DataLoader:
    sampler: Sampler[int] | list[int] = epoch_sampler if shuffle and epoch_sampler else indices.tolist()
    device = device or torch.device("cpu")
    workers = loader_workers(cfg, device)
    return DataLoader(dataset, batch_size=cfg.batch_size, sampler=sampler, collate_fn=_passthrough,
                      num_workers=workers, pin_memory=device.type == "cuda", drop_last=False,
                      persistent_workers=workers > 0, worker_init_fn=_seed_worker)


def _seed_worker(worker_id: int) -> None:
    seed = torch.initial_seed() % 2**32
    np.random.seed(seed)
    random.seed(seed)


def to_device(batch: Mapping[str, torch.Tensor], device: torch.device, channels_last: bool = False) -> Batch:
    out = {}
    for k, v in batch.items():
        v = v.to(device, non_blocking=True)
        if channels_last and v.dim() == 4:
            v = v.contiguous(memory_format=torch.channels_last)
        out[k] = v
    return out


WARM_UP = 0.15  # of the one-cycle schedule: the rate rises to its peak, then anneals to near zero


def patience_from(epochs: int) -> float:
    """The epoch after which stale epochs count: half-way down the anneal. Earlier, a model whose
    validation loss rises at the peak rate (the LSTM's does) stopped before the rate ever fell, kept its
    first epoch's weights, and never had the low-rate epochs where one-cycle training gains most."""
    return epochs * (WARM_UP + (1.0 - WARM_UP) / 2)


def fit(module: nn.Module, dataset: BatchedDataset, groups: np.ndarray, loss_fn: LossFn, cfg: TrainingConfig,
        progress: Progress | None = None, channels_last: bool = False,
        initial_state: dict[str, torch.Tensor] | None = None, checkpoint: Checkpointer | None = None) -> FitResult:
    """Train `module` on `dataset` (rows grouped by log in `groups`) and return the best weights.

    With a `checkpoint`, the loop's whole state is saved after every epoch and, when one is found at
    the start, training resumes after its epoch with the same sample order it would have had."""
    seed_everything(cfg.seed)
    device = pick_device(cfg.device)
    if initial_state is not None:
        module.load_state_dict(initial_state)
    module.to(device)
    if channels_last:
        module.to(memory_format=torch.channels_last)
    train_idx, val_idx = validation_split(groups, cfg.validation_fraction, cfg.seed)
    if cfg.max_validation_samples and len(val_idx) > cfg.max_validation_samples:
        rng = np.random.default_rng(cfg.seed)
        val_idx = np.sort(rng.choice(val_idx, cfg.max_validation_samples, replace=False))
    if len(train_idx) == 0:
        raise ConfigError("no training samples", samples=len(groups))
    sampler = _EpochSampler(train_idx, cfg.seed, cfg.max_train_samples)
    train_loader = make_loader(dataset, train_idx, cfg, True, sampler, device)
    val_loader = make_loader(dataset, val_idx, cfg, False, device=device) if len(val_idx) else None
    steps_per_epoch = max(1, math.ceil(len(sampler) / cfg.batch_size))
    opt = torch.optim.AdamW(module.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.learning_rate, total_steps=cfg.epochs * steps_per_epoch,
                                                pct_start=WARM_UP)
    # The weights validated, kept and shipped: an exponential average over about `average_epochs` epochs
    # where set. One epoch's weights rank the modes differently from the next; the average does not.
    ema = None
    if cfg.average_epochs > 0:
        decay = max(0.0, 1.0 - 1.0 / (cfg.average_epochs * steps_per_epoch))
        ema = AveragedModel(module, multi_avg_fn=get_ema_multi_avg_fn(decay), use_buffers=True)
    scored = module if ema is None else ema.module
    autocast = device.type == "cuda" and cfg.bf16
    result = FitResult(state_dict={}, device=device.type, samples=len(train_idx), validation_samples=len(val_idx))
    best = math.inf
    stale = 0
    trained = 0
    train_seconds = 0.0  # optimiser steps incl. loading, without validation: the throughput figure
    t_start = time.perf_counter()
    first_epoch = 0
    saved = checkpoint.load() if checkpoint is not None else None
    if saved is not None:
        state = torch.load(io.BytesIO(saved), map_location=device, weights_only=False)
        module.load_state_dict(state["module"])
        if ema is not None:
            ema.load_state_dict(state["average"])
        # The CPU generator too: a loss that draws (the scene model's mirroring) draws on where it was.
        torch.set_rng_state(state["rng"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        best, stale, trained, train_seconds = state["best"], state["stale"], state["trained"], state["train_seconds"]
        result.history, result.best_epoch, result.best_val_loss = state["history"], state["best_epoch"], \
            state["best_val_loss"]
        result.state_dict = state["best_state"]
        first_epoch = state["epoch"] + 1
        if state.get("stopped"):
            first_epoch = cfg.epochs
            result.stopped_early = True
    for epoch in range(first_epoch, cfg.epochs):
        sampler.epoch = epoch
        module.train()
        total, count = 0.0, 0
        t_epoch = time.perf_counter()
        for step, batch in enumerate(train_loader):
            batch = to_device(batch, device, channels_last)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=autocast):
                loss, n = loss_fn(module, batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip > 0:
                nn.utils.clip_grad_norm_(module.parameters(), cfg.grad_clip)
            opt.step()
            sched.step()
            if ema is not None:
                ema.update_parameters(module)
            total += float(loss.detach()) * n
            count += n
            trained += n
            if progress is not None:
                done = (epoch + (step + 1) / steps_per_epoch) / cfg.epochs
                progress(done, {"epoch": epoch + 1, "step": step + 1, "steps_per_epoch": steps_per_epoch,
                                "train_loss": round(total / max(count, 1), 5)})
        train_seconds += time.perf_counter() - t_epoch
        train_loss = total / max(count, 1)
        val_loss = evaluate_loss(scored, val_loader, loss_fn, device, autocast, channels_last) if val_loader else None
        record = {"epoch": epoch + 1, "train_loss": round(train_loss, 6),
                  "val_loss": None if val_loss is None else round(val_loss, 6),
                  "lr": round(sched.get_last_lr()[0], 8)}
        result.history.append(record)
        if progress is not None:
            progress((epoch + 1) / cfg.epochs, {"epoch": epoch + 1, "train_loss": record["train_loss"],
                                                "val_loss": record["val_loss"]})
        score = val_loss if val_loss is not None else train_loss
        if not math.isfinite(score):
            raise ConfigError("training diverged (loss is not finite); lower learning_rate", epoch=epoch + 1)
        if score < best - 1e-9:
            best, stale = score, 0
            result.best_epoch = epoch + 1
            result.best_val_loss = val_loss
            result.state_dict = {k: v.detach().to("cpu").clone() for k, v in scored.state_dict().items()}
        elif epoch + 1 > patience_from(cfg.epochs):
            stale += 1
            if stale >= cfg.patience:
                result.stopped_early = True
        if checkpoint is not None:
            buf = io.BytesIO()
            torch.save({"epoch": epoch, "module": module.state_dict(), "optimizer": opt.state_dict(),
                        "average": None if ema is None else ema.state_dict(), "rng": torch.get_rng_state(),
                        "scheduler": sched.state_dict(), "best": best, "stale": stale, "trained": trained,
                        "train_seconds": train_seconds, "history": result.history, "best_epoch": result.best_epoch,
                        "best_val_loss": result.best_val_loss, "best_state": result.state_dict,
                        "stopped": result.stopped_early}, buf)
            checkpoint.save(buf.getvalue())
        if result.stopped_early:
            break
    result.seconds = time.perf_counter() - t_start
    result.train_samples_per_s = trained / train_seconds if train_seconds > 0 else 0.0
    module.load_state_dict(result.state_dict)
    module.to("cpu")
    module.to(memory_format=torch.contiguous_format)
    return result


@torch.no_grad()
def evaluate_loss(module: nn.Module, loader: DataLoader, loss_fn: LossFn, device: torch.device, autocast: bool,
                  channels_last: bool = False) -> float:
    module.eval()
    total, count = 0.0, 0
    for batch in loader:
        batch = to_device(batch, device, channels_last)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=autocast):
            loss, n = loss_fn(module, batch)
        total += float(loss) * n
        count += n
    return total / max(count, 1)
