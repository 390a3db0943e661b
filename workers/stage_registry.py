"""Every pipeline stage, declared once: its name and order, its queue, whether it fans out per log, what
it reads and writes, and its body. The chain builder (workers/pipeline.py), the tasks (workers/tasks.py),
the API's job planning, the report (workers/package.py) and the dashboard all read this list.

Bodies are named, not imported: the API plans and enqueues jobs from this module without loading the
stage code (and PyTorch). A stage body takes the StageContext (workers/context.py) and returns
(output key, counters); a per-log stage's body takes (context, log) and returns (samples, reused).
Outputs are addressed by storage/artifact_keys.py, which is what lets a stage find its finished work.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from core.entry_points import load
from core.errors import ConfigError
from storage.settings import Settings


@dataclass(frozen=True, slots=True)
class Stage:
    name: str
    summary: str  # one line for people: the dashboard shows it beside the stage
    body: str  # "module:function"
    reads: tuple[str, ...]  # the stages whose outputs it reads
    writes: str  # what it publishes, as storage/artifact_keys.py lays it out
    per_log: bool = False  # one task per log (a chord); the parts are tracked in job_stage_parts
    counter: str | None = None  # per-log stages: the counter their parts' samples add up to
    train_queue: bool = False  # runs on FLEETCAST_TRAIN_QUEUE (the GPU queue where there is one)

    def queue(self, settings: Settings) -> str:
        return settings.train_queue if self.train_queue else "cpu"

    def function(self) -> Callable[..., Any]:
        return load(self.body)


STAGES: tuple[Stage, ...] = (
    Stage("validate", "every log of the job is a valid log of its area", "workers.feature_stages:validate",
          reads=(), writes="nothing (checks only)"),
    Stage("annotate", "future trajectories, and with a map scene labels, lane-sequence and exit features",
          "workers.feature_stages:annotate_log", reads=("validate",),
          writes="features/{labels,scene,lane_sequence,junction}/<log sha>/<hash>.npz", per_log=True,
          counter="samples_annotated"),
    Stage("extract", "history features of every obstacle and the pedestrians' neighbourhoods",
          "workers.feature_stages:extract_log", reads=("validate",),
          writes="features/{history,pedestrian}/<log sha>/<hash>.npz", per_log=True, counter="samples_extracted"),
    Stage("train", "every configured model on the training logs' rows", "workers.model_stages:train",
          reads=("annotate", "extract"), writes="models/train/<hash>/models.json", train_queue=True),
    Stage("tune", "the Kalman filter's process noise and the trajectory cost weights θ",
          "workers.model_stages:tune", reads=("train",), writes="models/tune/<hash>/models.json"),
    Stage("evaluate", "every model on the held-out logs' windows, sample predictions, the stable bundle beside",
          "workers.model_stages:evaluate", reads=("tune",),
          writes="reports/evaluate/<hash>.json (+ .samples.json, reports/stable/<hash>.json)"),
    Stage("package", "the signed, versioned bundle, its report and promotion", "workers.package:package",
          reads=("tune", "evaluate"), writes="bundles/<area>/<sha>.{tar,report.json,sig.json}"),
)

_BY_NAME = {s.name: s for s in STAGES}
STAGE_NAMES: tuple[str, ...] = tuple(_BY_NAME)


def stage(name: str) -> Stage:
    found = _BY_NAME.get(name)
    if found is None:
        raise ConfigError(f"unknown stage {name!r}; stages are {', '.join(STAGE_NAMES)}", stage=name)
    return found


def per_log_stages() -> tuple[Stage, ...]:
    return tuple(s for s in STAGES if s.per_log)


def plan_stages(requested: list[str] | None) -> list[str]:
    """The stages a job runs: all of them, or a prefix of the order (a stage needs its predecessors)."""
    if requested is None:
        return list(STAGE_NAMES)
    if not requested or list(requested) != list(STAGE_NAMES[: len(requested)]):
        raise ConfigError(f"stages must be a prefix of {', '.join(STAGE_NAMES)}; got {requested}", key="stages")
    return list(requested)
