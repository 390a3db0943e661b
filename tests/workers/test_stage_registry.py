"""The stage registry is the one declaration of the pipeline: its entries are consistent, every body it
names exists with the shape its kind needs, and the chain builder and job planning follow it."""

from __future__ import annotations

import inspect

import pytest

from core.errors import ConfigError
from storage.settings import Settings
from workers.stage_registry import STAGE_NAMES, STAGES, per_log_stages, plan_stages, stage


def test_each_stage_reads_only_stages_before_it_and_per_log_stages_name_their_counter():
    for i, st in enumerate(STAGES):
        assert set(st.reads) <= set(STAGE_NAMES[:i]), st.name
        assert (st.counter is not None) == st.per_log, st.name


def test_every_body_exists_and_takes_what_its_kind_is_given():
    for st in STAGES:
        params = list(inspect.signature(st.function()).parameters)
        assert params == (["ctx", "log"] if st.per_log else ["ctx"]), st.name


def test_queues_come_from_the_registry_and_the_settings():
    settings = Settings(train_queue="gpu")
    assert {st.name: st.queue(settings) for st in STAGES if st.queue(settings) != "cpu"} == {"train": "gpu"}
    assert [st.name for st in per_log_stages()] == ["annotate", "extract"]


def test_a_job_runs_a_prefix_of_the_stages_and_an_unknown_stage_is_named():
    assert plan_stages(None) == list(STAGE_NAMES)
    assert plan_stages(["validate", "annotate"]) == ["validate", "annotate"]
    with pytest.raises(ConfigError, match="prefix"):
        plan_stages(["validate", "train"])
    with pytest.raises(ConfigError, match="unknown stage 'deploy'"):
        stage("deploy")
