"""The whole path on real NGSIM data: importer → HTTP upload → Celery job → bundle pull → report,
with the report's constant-velocity ADE/FDE recomputed here independently from the raw MCAP."""

from __future__ import annotations

import hashlib
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from api.cli.client import FleetcastClient
from core.bundles.archive import read_verified_bundle
from core.models.registry import BASELINES

pytestmark = [pytest.mark.slow]

TRAIN = ["USA_Lanker-2_10_T-1", "USA_Lanker-2_11_T-1", "USA_Lanker-2_12_T-1", "USA_Lanker-2_17_T-1"]
# Its own group both by shared trajectories and by shared vehicle ids: no leak into training.
HELD_OUT = "USA_Lanker-2_15_T-1"
GEOFENCE = [[-118.365, 34.135], [-118.355, 34.135], [-118.355, 34.145], [-118.365, 34.145]]


@pytest.fixture(scope="module")
def lanker(ngsim_dir, tmp_path_factory):
    from core.importers.commonroad_scenarios import import_commonroad

    files = [ngsim_dir / f"{name}.xml.gz" for name in [*TRAIN, HELD_OUT]]
    (area,) = import_commonroad(files, tmp_path_factory.mktemp("ngsim"))
    groups = {tuple(g) for g in area.overlap_groups}
    assert (HELD_OUT,) in groups
    return area


def cv_metrics_from_raw_mcap(path: Path, horizon_steps: int, stride: int = 10) -> tuple[int, float, float]:
    """Constant velocity from the perceived velocity, windows every `stride` samples of each track
    (skipping a track's first sample, which has no history), full futures only."""
    tracks: dict[str, list[tuple[int, float, float, float, float]]] = defaultdict(list)
    with open(path, "rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages():
            if channel.topic != "/perception/obstacles":
                continue
            frame = json.loads(message.data)
            for o in frame["obstacles"]:
                tracks[o["track_id"]].append((frame["timestamp_ns"], o["x"], o["y"], o["vx"], o["vy"]))
    ade, fde = [], []
    for samples in tracks.values():
        samples.sort()
        by_time = {t: (x, y) for t, x, y, _, _ in samples}
        for rank, (t, x, y, vx, vy) in enumerate(samples):
            if rank % stride or rank == 0:
                continue
            future = [by_time.get(t + k * 100_000_000) for k in range(1, horizon_steps + 1)]
            if any(p is None for p in future):
                continue
            errs = [np.hypot(x + vx * 0.1 * k - fx, y + vy * 0.1 * k - fy)
                    for k, (fx, fy) in enumerate(future, start=1)]
            ade.append(np.mean(errs))
            fde.append(errs[-1])
    return len(ade), float(np.mean(ade)), float(np.mean(fde))


def test_ngsim_end_to_end(service, lanker, tmp_path):
    c = FleetcastClient(service.url, service.key)
    c.ensure_area("lankershim", GEOFENCE, (34.14, -118.36), "NGSIM Lankershim Blvd, Los Angeles")
    assert c.upload_map("lankershim", lanker.map_path)["summary"]["lanes"] > 10
    ids = {}
    for path in lanker.log_paths:
        row = c.upload_log("lankershim", path)
        ids[path.stem] = row["id"]
    rows = c.wait_logs("lankershim", list(ids.values()), timeout_s=120)
    assert all(r["status"] == "valid" for r in rows), [r["reason"] for r in rows]

    job = c.start_job("lankershim", eval_log_ids=[ids[HELD_OUT]], models=list(BASELINES))
    assert sorted(job["train_log_ids"]) == sorted(ids[n] for n in TRAIN)
    job = c.follow_job(job["id"], timeout_s=600)
    assert job["state"] == "succeeded", job
    train_stage = next(s for s in job["stages"] if s["name"] == "train")
    assert train_stage["counters"]["samples"] > 0

    meta = c.latest_bundle("lankershim")
    assert c.latest_bundle("lankershim", etag=f'"{meta["sha256"]}"') is None  # 304: still the latest
    archive = c.download_bundle(meta["id"], tmp_path / "bundle.tar")
    assert hashlib.sha256(archive.read_bytes()).hexdigest() == meta["sha256"]
    manifest, files = read_verified_bundle(archive)
    for entry in manifest["models"].values():
        assert hashlib.sha256(files[entry["path"]]).hexdigest() == entry["sha256"]
    shas = {p.stem: hashlib.sha256(p.read_bytes()).hexdigest() for p in lanker.log_paths}
    assert {x["sha256"] for x in manifest["training_logs"]} == {shas[n] for n in TRAIN}
    assert [x["sha256"] for x in manifest["eval_logs"]] == [shas[HELD_OUT]]

    report = c.report(meta["id"])
    assert report["split"]["eval_logs"][0]["road_test_id"] == HELD_OUT
    held_out = next(p for p in lanker.log_paths if p.stem == HELD_OUT)
    for horizon_s in (1.0, 3.0):
        count, ade, fde = cv_metrics_from_raw_mcap(held_out, int(horizon_s * 10))
        got = next(m for m in report["metrics"]["constant_velocity"]["overall"] if m["horizon_s"] == horizon_s)
        assert got["count"] == count
        assert got["ade_m"] == pytest.approx(ade, rel=1e-6)
        assert got["fde_m"] == pytest.approx(fde, rel=1e-6)
    labels = report["labels"]
    annotate = next(s for s in job["stages"] if s["name"] == "annotate")
    assert labels["samples"] == annotate["counters"]["samples_annotated"] == sum(labels["behaviour"].values())
    assert labels["behaviour"]["turn_left"] > 0 and labels["behaviour"]["straight"] > 0
    assert labels["lane_valid_share_moving_vehicles"] > 0.95
    assert labels["priority"]["normal"] == labels["samples"]  # NGSIM has no ego: the documented fallback
    kf3 = next(m for m in report["metrics"]["kalman"]["overall"] if m["horizon_s"] == 3.0)
    assert kf3["count"] == count and kf3["ade_m"] > 0
