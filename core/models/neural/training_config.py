"""The fields every learned model's config carries (flattened into it, so the jobs API can override
any); torch-free, like every family's config."""

from __future__ import annotations

from dataclasses import dataclass

from core.checks import number
from core.errors import ConfigError


@dataclass(frozen=True)
class TrainingConfig:
    """Fields every learned model's config carries (flattened into it so the jobs API can override any)."""

    epochs: int = 20
    batch_size: int = 64
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    patience: int = 4  # epochs without validation improvement before stopping
    validation_fraction: float = 0.2  # of the training logs, held out for early stopping
    max_train_samples: int = 0  # 0: all; else a seeded random subset per epoch (bounds CPU time)
    max_validation_samples: int = 2000  # a fixed seeded subset of the held-out logs; 0: all
    grad_clip: float = 1.0
    average_epochs: float = 0.0  # > 0: validate and keep an exponential average of the weights over ~this many
    seed: int = 0
    device: str = "auto"  # auto | cpu | cuda
    loader_workers: int = -1  # -1: none on the CPU, min(8, cores - 1) on CUDA (rasters render there)
    bf16: bool = True  # autocast on CUDA only; CPU trains in fp32

    def __post_init__(self) -> None:
        s = "models.training"
        number(s, "epochs", self.epochs, 1, 10_000, integer=True)
        number(s, "batch_size", self.batch_size, 1, 65_536, integer=True)
        number(s, "learning_rate", self.learning_rate, 0.0, 10.0, open_lo=True)
        number(s, "weight_decay", self.weight_decay, 0.0, 10.0)
        number(s, "patience", self.patience, 1, 10_000, integer=True)
        number(s, "validation_fraction", self.validation_fraction, 0.0, 0.9)
        number(s, "max_train_samples", self.max_train_samples, 0, 10**9, integer=True)
        number(s, "max_validation_samples", self.max_validation_samples, 0, 10**9, integer=True)
        number(s, "grad_clip", self.grad_clip, 0.0, 1e6)
        number(s, "average_epochs", self.average_epochs, 0.0, 1000.0)
        number(s, "seed", self.seed, 0, 2**31 - 1, integer=True)
        number(s, "loader_workers", self.loader_workers, -1, 64, integer=True)
        if self.device not in ("auto", "cpu", "cuda"):
            raise ConfigError("device must be auto, cpu or cuda", section=s, key="device", value=self.device)

    # The job's compute estimate (core/pipeline/budget.py) asks each family what one training sample
    # costs on the reference machine (docs/benchmarks.md), from its measured figure scaled by its sizes.
    def sample_seconds(self) -> float:
        """Seconds of one training step's share per sample (forward, backward, optimiser), rounded up."""
        return 1e-3

    def sample_activation_bytes(self) -> float:
        """Memory one sample of a training batch holds for the backward pass."""
        return 1e6

    def sample_types(self) -> tuple[str, ...] | None:
        """The obstacle types the family trains and is evaluated on; None: every type."""
        return None
