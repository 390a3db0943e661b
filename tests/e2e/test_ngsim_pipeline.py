"""The whole path on real NGSIM data: importer → HTTP upload → Celery job → bundle pull → report,
with the report's constant-velocity ADE/FDE recomputed here independently from the raw MCAP."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from api.cli.client import FleetcastClient
from api.cli.foxglove_scene import TOPICS
from core.bundles.archive import read_verified_bundle
from core.models.onnx_session import run_onnx
from core.models.registry import DEFAULT_MODELS
from tests.api.test_foxglove_scene import decoded

pytestmark = [pytest.mark.slow]

TRAIN = ["USA_Lanker-2_10_T-1", "USA_Lanker-2_11_T-1", "USA_Lanker-2_12_T-1", "USA_Lanker-2_17_T-1"]
# Its own group both by shared trajectories and by shared vehicle ids: no leak into training.
HELD_OUT = "USA_Lanker-2_15_T-1"
# Every model, on a schedule small enough for CI: what is checked is that each trains on the workers,
# exports, bundles and is evaluated on the same held-out windows, not how accurate it gets.
_TINY_NET = {"epochs": 1, "max_train_samples": 64, "max_validation_samples": 64, "batch_size": 32}
_TINY_MAP = {**_TINY_NET, "raster_px": 64, "width_mult": 0.25, "map_dim": 8, "hidden": 16, "embed": 8}
TINY_MODELS = {"lstm": {**_TINY_NET, "hidden": 16, "embed": 8}, "semantic_lstm": _TINY_MAP,
               "semantic_lstm_uncertainty": _TINY_MAP, "junction_exit": _TINY_NET, "lane_sequence": _TINY_NET,
               "pedestrian": _TINY_NET, "scene": {**_TINY_NET, "hidden": 16, "heads": 2, "layers": 1}}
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

    job = c.start_job("lankershim", eval_log_ids=[ids[HELD_OUT]], config={"models": TINY_MODELS})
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
    _check_learned_models(manifest, files, report)
    _check_trajectory_cost(manifest, report, cv3_count=count)
    _check_replay_equals_report(archive, held_out, report, tmp_path)
    # The map the job trained on travels in the bundle, listed and hashed like every other file.
    from core.maps.io import load_map

    assert manifest["map"]["path"] == "map.json" and manifest["files"]["map.json"]["length"] == len(files["map.json"])
    assert len(load_map(files["map.json"]).lanes) > 10

    # Moving to a new area: a job warm-started from this bundle reports it zero-shot beside its own.
    warm = c.follow_job(c.start_job("lankershim", eval_log_ids=[ids[HELD_OUT]], config={"models": TINY_MODELS},
                                    warm_start_bundle_id=meta["id"])["id"], timeout_s=600)
    assert warm["state"] == "succeeded", warm
    warm_report = c.report(warm["bundle_id"])
    assert warm_report["zero_shot"]["bundle_id"] == meta["id"]
    zs = warm_report["zero_shot"]["metrics"]["lstm"]["overall"]
    assert [m["count"] for m in zs] == [m["count"] for m in warm_report["metrics"]["lstm"]["overall"]]
    assert warm_report["training"]["fit"]["lstm"]["warm_started"] is True


def _check_learned_models(manifest: dict, files: dict[str, bytes], report: dict) -> None:
    fit = report["training"]["fit"]
    assert set(fit) == set(DEFAULT_MODELS)
    # NGSIM records cars only: the pedestrian model has nothing to learn from and says so.
    assert "pedestrian" in fit["pedestrian"]["skipped"] or "no rows" in fit["pedestrian"]["skipped"]
    trained = {n for n, f in fit.items() if "skipped" not in f}
    assert trained == set(DEFAULT_MODELS) - {"pedestrian"} == set(manifest["models"])
    cv = {m["horizon_s"]: m["count"] for m in report["metrics"]["constant_velocity"]["overall"]}
    for name in ("lstm", "semantic_lstm", "semantic_lstm_uncertainty"):
        # The same held-out windows for every trajectory model, baselines included.
        assert {m["horizon_s"]: m["count"] for m in report["metrics"][name]["overall"]} == cv
        assert report["metrics"][name]["by_behaviour"]["straight"][1]["count"] > 0
    unc = {u["horizon_s"]: u for u in report["metrics"]["semantic_lstm_uncertainty"]["uncertainty"]}
    assert unc[3.0]["count"] == cv[3.0] and 0 <= unc[3.0]["inside_1sigma"] <= unc[3.0]["inside_2sigma"] <= 1
    for name in ("junction_exit", "lane_sequence"):
        res = report["metrics"][name]
        assert res["model"]["count"] == res["baseline"]["count"] > 0
    for name in trained - {"constant_velocity", "kalman"}:
        entry = manifest["models"][name]
        assert entry["backend"] == "onnx" and entry["signature"]["inputs"], name
        graph = files[entry["artifacts"]["model.onnx"]]
        feeds = {i["name"]: _example_input(i) for i in entry["signature"]["inputs"]}
        (out, *_) = run_onnx(graph, feeds)
        assert out.shape[0] == 2 and np.isfinite(out).all(), name


def _check_trajectory_cost(manifest: dict, report: dict, cv3_count: int) -> None:
    """The tune stage learned θ for the area; the bundle carries it and the report evaluates the
    intention + generation pipeline beside the direct models, on the same held-out windows."""
    cost = manifest["trajectory_cost"]
    assert cost["source"] == "tuned", cost
    tuned = report["tuning"]["trajectory_cost"]
    assert cost["weights"] == tuned["weights"] and cost["datums"] == tuned["datums"]["used"] > 100
    theta = np.array(list(cost["theta"].values()))
    assert (theta >= 0).all() and abs(theta.sum() - 1.0) < 1e-5
    # NGSIM has no ego: collision cannot be tuned, and says so.
    assert cost["identifiable"] == {"acceleration": True, "centripetal": True, "collision": False}
    assert cost["generation"]["horizon_s"] == 8.0
    for name in ("generation", "generation_apollo", "generation_uniform"):
        at3 = next(m for m in report["metrics"][name]["overall"] if m["horizon_s"] == 3.0)
        assert at3["count"] == cv3_count and 0 < at3["ade_m"] < 3.0, name
    assert report["metrics"]["generation"]["theta"] == tuned["weights"]
    assert report["metrics"]["generation"]["priors"] == {"junction_exit": "model", "lane_sequence": "model"}


def _check_replay_equals_report(archive: Path, log_path: Path, report: dict, tmp_path: Path) -> None:
    """`fleetcast replay` runs the bundle on the onboard runtime over the held-out log, frame by frame,
    and gets the report's figures: the same windows, the same counts, the same ADE/FDE (the learned
    models and generation within ONNX-against-torch rounding, the analytic models exactly)."""
    out = tmp_path / "pred.mcap"
    done = subprocess.run([sys.executable, "-m", "api.cli.main", "replay", str(archive), str(log_path),
                           "--out", str(out), "--json"], capture_output=True, text=True, timeout=600, check=True)
    replayed = json.loads(done.stdout)
    # History-only models, the semantic-map models on rasters drawn onboard from the bundle's static
    # layer, and generation with the bundle's map, θ and intention models (ONNX priors).
    assert set(replayed["metrics"]) == {"constant_velocity", "kalman", "lstm", "semantic_lstm",
                                        "semantic_lstm_uncertainty", "generation", "scene"}
    for name, got in replayed["metrics"].items():
        want = {m["horizon_s"]: m for m in report["metrics"][name]["overall"]}
        for row in got["overall"]:
            ref = want[row["horizon_s"]]
            assert row["count"] == ref["count"], (name, row, ref)
            if ref["count"] == 0:
                continue
            # The LSTM: ONNX against torch; generation: an ONNX prior can flip a near-tie between two
            # candidates where torch's did not, which moves a mean by a few millimetres.
            tol = {"lstm": 1e-3, "semantic_lstm": 1e-3, "semantic_lstm_uncertainty": 1e-3, "scene": 1e-3,
                   "generation": 1e-2}.get(name, 1e-9)
            assert abs(row["ade_m"] - ref["ade_m"]) <= tol and abs(row["fde_m"] - ref["fde_m"]) <= tol, (name, row, ref)
            # The multi-modal figures too: the scene model's six modes, k = 1 for the others.
            assert row["modes"] == ref["modes"] == (6 if name == "scene" else 1), (name, row)
            for key in ("min_ade6_m", "min_fde6_m", "brier_min_fde6_m", "miss_rate_6", "miss_rate_1"):
                assert abs(row[key] - ref[key]) <= max(tol, 1e-9) * (1 if key.endswith("_m") else 10), (name, key)
    # Beside the JSON predictions, Foxglove scene channels: the bundle's map, the obstacles, their ground
    # truth and the predicted modes, one update per frame, in foxglove-sdk's published schema.
    topics = decoded(out)
    assert set(topics) == {"/prediction/obstacles", *TOPICS.values()}
    frames = len(topics["/prediction/obstacles"])
    assert frames > 10 and all(len(topics[TOPICS[k]]) == frames for k in ("obstacles", "truth", "predictions"))
    (scene_map,) = topics[TOPICS["map"]]
    assert {e.id for e in scene_map.entities} >= {"lanes", "junctions"}
    # Each dispatched prediction drawn with as many lines as it has modes (1 for a single trajectory).
    for doc, update in zip(topics["/prediction/obstacles"], topics[TOPICS["predictions"]], strict=True):
        want = {p["track_id"]: len(p.get("modes", [p["points"]])) for p in doc["predictions"]}
        assert {e.id: len(e.lines) for e in update.entities} == want


def _example_input(spec: dict) -> np.ndarray:
    # Named axes are dynamic: the batch, and the scene model's distinct lane pieces.
    shape = [2 if d == "batch" else 3 if isinstance(d, str) and not d.isdigit() else int(d) for d in spec["shape"]]
    if spec["dtype"] == "bool":
        return np.ones(shape, dtype=bool)
    if spec["dtype"] == "int64":
        return np.zeros(shape, dtype=np.int64)  # indices: piece 0 exists whatever the axis' length
    return np.random.default_rng(0).random(shape, dtype=np.float32)
