"""A job's compute estimate, made from its config and its data before it is accepted (docs/api.md,
"Compute budget").

Each stage's work is the product of what the config sets and what the data holds: training samples
× epochs × a model's cost per sample, grid sizes × windows, candidates per window. The unit costs are
seconds of one worker on the reference machine (the 2-core CPU of docs/benchmarks.md), measured there,
and each is rounded up, so that the estimate is an upper bound of a plausible run: early stopping,
fewer candidate paths or a faster machine only make the job shorter. The point is to refuse a job that
would hold a worker for days, or a training batch that cannot fit in memory, before it starts.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from core.models.registry import family, model_config
from core.pipeline.config import JobConfig

# Seconds per obstacle sample of the per-log stages (docs/benchmarks.md: decode about 1e5 samples/s,
# annotation with the scene labels and vector features about 2e4, extraction about 1e5).
VALIDATE_S_PER_SAMPLE = 2e-5
ANNOTATE_S_PER_SAMPLE = 1e-4
EXTRACT_S_PER_SAMPLE = 3e-5
# One Kalman filter run over one step of one window, scored (tune stage, per noise value of the grid):
# 1.4 µs measured over 18,000 windows of 30 steps.
KALMAN_S_PER_WINDOW_STEP = 2e-6
# One candidate trajectory generated and costed (about 200 obstacles/s per core at 100 candidates).
GENERATE_S_PER_CANDIDATE = 5e-5
# One hinge term of the Siamese tuner per optimisation step (vectorised over datums and negatives).
AUTOTUNE_S_PER_TERM = 1e-7
PACKAGE_S = 60.0  # ONNX export, the report and signing: small and fixed
# A validation or evaluation pass runs the network forward only: about a third of a training step.
FORWARD_SHARE = 1 / 3


@dataclass(frozen=True, slots=True)
class DataSize:
    """Obstacle samples (one per obstacle per frame) by type, in the training and the held-out logs."""

    train: Mapping[str, int]
    held_out: Mapping[str, int]
    has_map: bool = True


@dataclass(frozen=True, slots=True)
class StageCost:
    stage: str
    what: str
    seconds: float
    why: str  # the product the figure came from, for the refusal's message

    def as_dict(self) -> dict[str, object]:
        return {"stage": self.stage, "what": self.what, "seconds": round(self.seconds, 1), "why": self.why}


@dataclass(frozen=True, slots=True)
class Estimate:
    costs: tuple[StageCost, ...]
    peak_batch_bytes: float  # the largest training batch's activations, among the job's models
    peak_batch_model: str | None

    @property
    def seconds(self) -> float:
        return sum(c.seconds for c in self.costs)

    def largest(self) -> StageCost:
        return max(self.costs, key=lambda c: c.seconds)

    def as_dict(self) -> dict[str, object]:
        return {"seconds": round(self.seconds, 1), "hours": round(self.seconds / 3600, 2),
                "peak_batch_gib": round(self.peak_batch_bytes / 2**30, 2),
                "costs": [c.as_dict() for c in sorted(self.costs, key=lambda c: -c.seconds)]}


def _total(counts: Mapping[str, int], types: Iterable[str] | None = None) -> int:
    return sum(n for t, n in counts.items() if types is None or t in types)


def _n(x: float) -> str:
    return f"{x:,.0f}" if x >= 10 else f"{x:g}"


def estimate_job(cfg: JobConfig, stages: Iterable[str], data: DataSize) -> Estimate:
    stages = set(stages)
    all_samples = _total(data.train) + _total(data.held_out)
    costs: list[StageCost] = []
    for stage, unit in (("validate", VALIDATE_S_PER_SAMPLE), ("annotate", ANNOTATE_S_PER_SAMPLE),
                        ("extract", EXTRACT_S_PER_SAMPLE)):
        if stage in stages:
            costs.append(StageCost(stage, "every log", all_samples * unit,
                                   f"{_n(all_samples)} obstacle samples × {unit * 1e3:g} ms"))
    peak, peak_model = 0.0, None
    if "train" in stages:
        for name in cfg.models:
            cost, batch_bytes = _training(cfg, name, data)
            if cost is not None:
                costs.append(cost)
            if batch_bytes > peak:
                peak, peak_model = batch_bytes, name
    if "tune" in stages:
        costs.extend(_tuning(cfg, data))
    if "evaluate" in stages:
        costs.extend(_evaluation(cfg, data))
    if "package" in stages:
        costs.append(StageCost("package", "bundle", PACKAGE_S, "fixed"))
    return Estimate(tuple(costs), peak, peak_model)


def _model_config(cfg: JobConfig, name: str):  # noqa: ANN202 - the family's TrainingConfig subclass
    return model_config(name, cfg.model_overrides.get(name))


def _training(cfg: JobConfig, name: str, data: DataSize) -> tuple[StageCost | None, float]:
    if family(name).baseline:
        return None, 0.0  # analytic: nothing to train (the Kalman filter's grid is the tune stage's)
    mc = _model_config(cfg, name)
    types = mc.sample_types()
    windows = min(cfg.training.max_samples, _windows(data.train, cfg.training.stride_steps, types))
    per_epoch = windows * (1 - mc.validation_fraction)
    if mc.max_train_samples:
        per_epoch = min(per_epoch, mc.max_train_samples)
    validation = windows * mc.validation_fraction
    if mc.max_validation_samples:
        validation = min(validation, mc.max_validation_samples)
    step = mc.sample_seconds()
    seconds = mc.epochs * (per_epoch + validation * FORWARD_SHARE) * step
    why = (f"{mc.epochs} epochs × ({_n(per_epoch)} samples + {_n(validation)} validated) × "
           f"{step * 1e3:.3g} ms")
    return StageCost("train", name, seconds, why), mc.batch_size * mc.sample_activation_bytes()


def _windows(counts: Mapping[str, int], stride: int, types: Iterable[str] | None = None) -> float:
    return _total(counts, types) / stride


def _tuning(cfg: JobConfig, data: DataSize) -> list[StageCost]:
    out = []
    if "kalman" in cfg.models:
        tc = cfg.tune
        windows = min(tc.max_windows, _windows(data.train, cfg.training.stride_steps))
        steps = math.ceil(tc.horizon_s / cfg.evaluation.step_s)
        grid = len(tc.kalman_process_noise_grid)
        out.append(StageCost("tune", "kalman process noise", grid * windows * steps * KALMAN_S_PER_WINDOW_STEP,
                             f"{grid} noise values × {_n(windows)} windows × {steps} steps × "
                             f"{KALMAN_S_PER_WINDOW_STEP * 1e6:g} µs"))
    if data.has_map:
        gen, auto = cfg.generation, cfg.autotune
        datums = min(auto.max_datums, _windows(data.train, cfg.training.stride_steps, ("vehicle",)))
        candidates = cfg.labels.max_candidates * gen.profiles_per_path
        generate = datums * candidates * GENERATE_S_PER_CANDIDATE
        fit = len(auto.margins) * auto.steps * datums * (auto.negatives + 1) * AUTOTUNE_S_PER_TERM
        out.append(StageCost("tune", "trajectory cost weights", generate + fit,
                             f"{_n(datums)} datums × {_n(candidates)} candidates × "
                             f"{GENERATE_S_PER_CANDIDATE * 1e3:g} ms + {len(auto.margins)} margins × "
                             f"{_n(auto.steps)} steps × {_n(datums)} datums × {auto.negatives + 1} terms × "
                             f"{AUTOTUNE_S_PER_TERM * 1e6:g} µs"))
    return out


def _evaluation(cfg: JobConfig, data: DataSize) -> list[StageCost]:
    out = []
    stride = cfg.evaluation.stride_steps
    for name in cfg.models:
        if family(name).baseline:
            continue
        mc = _model_config(cfg, name)
        windows = _windows(data.held_out, stride, mc.sample_types())
        step = mc.sample_seconds() * FORWARD_SHARE
        out.append(StageCost("evaluate", name, windows * step, f"{_n(windows)} windows × {step * 1e3:.3g} ms"))
    if data.has_map:
        windows = _windows(data.held_out, stride, ("vehicle",))
        candidates = cfg.labels.max_candidates * cfg.generation.profiles_per_path
        out.append(StageCost("evaluate", "trajectory generation", windows * candidates * GENERATE_S_PER_CANDIDATE,
                             f"{_n(windows)} windows × {_n(candidates)} candidates × "
                             f"{GENERATE_S_PER_CANDIDATE * 1e3:g} ms"))
    return out
