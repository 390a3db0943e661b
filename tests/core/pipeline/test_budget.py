"""The job compute estimate (core/pipeline/budget.py): the hostile configs of issue 17 come out at days
or more, a default job on an area of Lankershim-2's size well inside a day, and each part scales with
what the config asks for."""

from __future__ import annotations

import pytest

from core.pipeline.budget import DataSize, estimate_job
from core.pipeline.config import job_config
from workers.stage_registry import plan_stages

STAGES = plan_stages(None)
# About Lankershim-2's job: 36,000 vehicle samples in the training logs, 9,000 held out.
LANKER = DataSize({"vehicle": 36_000, "pedestrian": 0}, {"vehicle": 9_000, "pedestrian": 0})
DAY_S = 24 * 3600


def _hours(models, config, data=LANKER) -> float:
    return estimate_job(job_config(models, config), STAGES, data).seconds / 3600


def test_a_default_job_is_inside_a_day_and_a_short_one_inside_an_hour():
    assert 1 < _hours(None, {}) < 24  # every model, the paper's 224 px rasters included
    assert _hours(["constant_velocity", "kalman", "lstm", "scene"], {}) < 1


@pytest.mark.parametrize("models,config,largest", [
    (["semantic_lstm"], {"models": {"semantic_lstm": {"epochs": 10000, "raster_px": 1024, "batch_size": 65536,
                                                      "width_mult": 4, "map_dim": 4096}}}, "semantic_lstm"),
    (["constant_velocity"], {"generation": {"end_times_s": [1 + i / 100 for i in range(300)],
                                            "mean_accels_mps2": [i / 100 - 1.5 for i in range(300)],
                                            "lateral_times_s": [1 + i / 100 for i in range(300)]}},
     "trajectory cost weights"),
    (["kalman"], {"tune": {"kalman_process_noise_grid": [0.01 + i * 1e-4 for i in range(200_000)]}},
     "kalman process noise"),
    (["constant_velocity"], {"autotune": {"steps": 1_000_000, "negatives": 10_000, "max_datums": 10_000_000}},
     "trajectory cost weights"),
])
def test_the_configs_that_would_hold_a_worker_for_days_are_estimated_at_days(models, config, largest):
    estimate = estimate_job(job_config(models, config), STAGES, LANKER)
    assert estimate.seconds > 2 * DAY_S
    assert estimate.largest().what == largest and estimate.largest().why  # the refusal can say why


def test_training_scales_with_epochs_samples_and_raster_and_counts_only_its_own_types():
    def train_s(name, overrides, data=LANKER):
        est = estimate_job(job_config([name], {"models": {name: overrides}}), ["train"], data)
        return next(c.seconds for c in est.costs if c.what == name)

    assert train_s("lstm", {"epochs": 40}) == pytest.approx(2 * train_s("lstm", {"epochs": 20}))
    assert train_s("lstm", {"max_train_samples": 1000}) < train_s("lstm", {}) / 5
    assert train_s("semantic_lstm", {"raster_px": 448}) > 3.5 * train_s("semantic_lstm", {"raster_px": 224})
    # The pedestrian model trains on pedestrians only: vehicles cost it nothing.
    crowd = DataSize({"vehicle": 36_000, "pedestrian": 1_000}, {"vehicle": 9_000, "pedestrian": 100})
    assert train_s("pedestrian", {}, crowd) < train_s("lstm", {}, crowd) / 10


def test_a_batch_that_cannot_fit_is_named_with_its_memory():
    est = estimate_job(job_config(["lstm", "semantic_lstm"], {"models": {"semantic_lstm": {"batch_size": 4096}}}),
                       STAGES, LANKER)
    assert est.peak_batch_model == "semantic_lstm" and est.peak_batch_bytes > 300 * 2**30
