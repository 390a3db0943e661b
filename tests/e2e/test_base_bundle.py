"""Learning across areas, then adapting (docs/api.md, "Base bundles"), on real NGSIM data through HTTP
and the workers: a base job trains on two areas' logs, each read on its own area's map (or none); a
third area fine-tunes from that bundle, and its report sets the base bundle zero-shot, the fine-tuned
models and the area's from-scratch stable bundle side by side on the same held-out rows."""

from __future__ import annotations

import pytest

from api.cli.client import ClientError, FleetcastClient
from api.cli.report_tables import adaptation_table
from core.importers.commonroad_scenarios import import_commonroad

pytestmark = [pytest.mark.slow]

GEOFENCE = [[-118.40, 34.10], [-118.30, 34.10], [-118.30, 34.18], [-118.40, 34.18]]
BASE_OWN = ["USA_Lanker-1_10_T-1", "USA_Lanker-1_11_T-1"]  # the base job's own area, with its map
BASE_OTHER = ["USA_US101-1_1_T-1", "USA_US101-2_1_T-1"]  # a second area: freeway sections, no map
TARGET = ["USA_Lanker-2_10_T-1", "USA_Lanker-2_11_T-1", "USA_Lanker-2_15_T-1"]  # the last one held out
TINY = {"epochs": 1, "max_train_samples": 64, "max_validation_samples": 64, "batch_size": 32, "hidden": 16,
        "heads": 2, "layers": 1}
MODELS = ["constant_velocity", "scene"]


def _area(c: FleetcastClient, name: str, ngsim_dir, tmp_path, scenarios: list[str], with_map: bool) -> dict:  # noqa: ANN001
    imported = import_commonroad([ngsim_dir / f"{s}.xml.gz" for s in scenarios], tmp_path / name)
    c.ensure_area(name, GEOFENCE, (34.14, -118.36), f"NGSIM {name}")
    if with_map:
        (area,) = imported
        c.upload_map(name, area.map_path)
    ids = {p.stem: c.upload_log(name, p)["id"] for a in imported for p in a.log_paths}
    assert all(r["status"] == "valid" for r in c.wait_logs(name, list(ids.values()), timeout_s=180))
    return ids


def test_a_base_bundle_trains_across_areas_and_another_area_adapts_it(service, ngsim_dir, tmp_path):
    c = FleetcastClient(service.url, service.key)
    own = _area(c, "lanker1", ngsim_dir, tmp_path, BASE_OWN, with_map=True)
    other = _area(c, "us101", ngsim_dir, tmp_path, BASE_OTHER, with_map=False)
    target = _area(c, "lanker2", ngsim_dir, tmp_path, TARGET, with_map=True)
    config = {"models": {"scene": TINY}}
    held_out = [target[TARGET[-1]]]

    # From scratch in the target area first: its first bundle becomes the area's stable one.
    scratch = c.follow_job(c.start_job("lanker2", models=MODELS, eval_log_ids=held_out, config=config)["id"],
                           timeout_s=600)
    assert scratch["state"] == "succeeded", scratch

    with pytest.raises(ClientError, match="not found"):
        c.start_job("lanker1", models=MODELS, base_areas=["nowhere"], config=config)
    base = c.start_job("lanker1", models=MODELS, base_areas=["us101"], eval_log_ids=[own[BASE_OWN[-1]]],
                       config=config)
    # The other area's logs train; evaluation stays on the job's own held-out log.
    assert set(base["train_log_ids"]) == {own[BASE_OWN[0]], *other.values()}
    assert base["eval_log_ids"] == [own[BASE_OWN[-1]]]
    base = c.follow_job(base["id"], timeout_s=600)
    assert base["state"] == "succeeded", base
    base_report = c.report(base["bundle_id"])
    assert base_report["split"]["base_areas"] == ["us101"] and base_report["split"]["base_logs"] == 2
    # Every log was annotated, each on its own area's map: the map-less area's got future labels only,
    # so the scene labels count the job's own area's samples alone.
    annotate = next(s for s in base["stages"] if s["name"] == "annotate")
    assert 0 < base_report["labels"]["samples"] < annotate["counters"]["samples_annotated"]
    fit = base_report["training"]["fit"]["scene"]
    assert "skipped" not in fit and fit["samples"] > 0

    warm = c.follow_job(c.start_job("lanker2", models=MODELS, eval_log_ids=held_out, config=config,
                                    warm_start_bundle_id=base["bundle_id"])["id"], timeout_s=600)
    assert warm["state"] == "succeeded", warm
    report = c.report(warm["bundle_id"])
    assert report["training"]["fit"]["scene"]["warm_started"] is True
    assert report["promotion"]["stable_trained"] == "from scratch"
    title, columns, rows = adaptation_table(report)
    scene = {r[1].split(" (")[0]: r for r in rows if r[0] == "scene"}
    assert set(scene) == {"from scratch", "source bundle, zero-shot", "fine-tuned here"}, rows
    # All three on the same held-out windows.
    assert len({r[4] for r in scene.values()}) == 1 and int(scene["fine-tuned here"][4]) > 0
    assert "from scratch" in title
