"""The job spec is typed and versioned: what the API stores is what a stage reads back, a spec of a
version this release does not know is refused with its version named, and specs written before the
version field existed read as version 1."""

from __future__ import annotations

import pytest

from core.errors import ConfigError
from core.models.registry import BASELINES
from core.pipeline.config import job_config
from core.pipeline.spec import SPEC_VERSION, JobSpec


def _spec() -> JobSpec:
    return JobSpec(("a", "b"), ("c",), ("validate", "annotate"), job_config(list(BASELINES), None).as_dict(),
                   "map-1", None)


def test_a_stored_spec_reads_back_the_same_and_parses_its_config():
    spec = _spec()
    again = JobSpec.from_dict(spec.as_dict())
    assert again == spec and again.log_ids == ["a", "b", "c"] and again.models == list(BASELINES)
    assert again.job_config() == job_config(list(BASELINES), None)


def test_a_spec_without_a_version_is_version_one_and_another_version_is_refused():
    doc = _spec().as_dict()
    del doc["version"]
    assert JobSpec.from_dict(doc).version == SPEC_VERSION == 1
    with pytest.raises(ConfigError, match="version 2"):
        JobSpec.from_dict({**doc, "version": 2})
    with pytest.raises(ConfigError, match="'stages'"):
        JobSpec.from_dict({k: v for k, v in doc.items() if k != "stages"})
