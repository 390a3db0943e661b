"""The intersection-exit MLP on synthetic junction rows whose true exit is the one most aligned with the
obstacle's heading: masked softmax, learning, ONNX parity, artifacts, seeded reproducibility."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from core.errors import ConfigError
from core.evaluation.classification import class_metrics
from core.labels.classes import N_SECTORS, Special
from core.models.base import OutputKind, TrainingData
from core.models.class_heuristics import nearest_exit_by_heading
from core.models.intentions.junction_exit import JunctionExitModel
from core.models.intentions.model import usable_rows
from core.models.onnx_session import run_onnx
from tests.core.models.candidate_data import TINY, straight_history


def junction_data(n: int, seed: int, logs: int = 5, no_exit_share: float = 0.05) -> TrainingData:
    rng = np.random.default_rng(seed)
    mask = rng.random((n, N_SECTORS)) < 0.3
    mask[np.arange(n), rng.integers(0, N_SECTORS, n)] = True
    mask[rng.random(n) < no_exit_share] = False
    bearing = np.deg2rad(30.0 * np.arange(N_SECTORS))[None] + rng.uniform(-0.2, 0.2, (n, N_SECTORS))
    dist = rng.uniform(5.0, 30.0, (n, N_SECTORS))
    heading = rng.uniform(-np.pi, np.pi, (n, N_SECTORS))
    points = np.stack([dist * np.cos(bearing), dist * np.sin(bearing), dist, heading], -1) * mask[..., None]
    label = np.argmin(np.where(mask, np.abs(heading), np.inf), axis=1).astype(np.int8)
    label[~mask.any(1)] = Special.NOT_APPLICABLE
    features = {"history": straight_history(n, 20, rng, 12.0),
                "junction": {"exit_points": points.astype(np.float32), "exit_mask": mask}}
    return TrainingData(features, np.zeros((n, 30, 2)), np.ones((n, 30), bool), 0.1,
                        log_index=np.arange(n) % logs, labels={"exit_label": label})


@pytest.fixture(scope="module")
def trained() -> JunctionExitModel:
    model = JunctionExitModel.from_overrides(TINY)
    model.fit(junction_data(2000, seed=1))
    return model


def test_fit_trains_on_labelled_rows_and_validates_on_whole_held_out_logs(trained):
    data = junction_data(2000, seed=1)
    labelled = data.labels["exit_label"] >= 0
    fit = trained.params["fit"]
    assert fit["samples"] + fit["validation_samples"] == int(labelled.sum())
    # 5 logs, validation_fraction 0.2: exactly one log is held out.
    per_log = np.bincount(data.log_index[labelled])
    assert fit["validation_samples"] in per_log.tolist()


def test_probabilities_sum_to_one_over_available_exits_and_a_row_without_exits_is_zero():
    data = junction_data(200, seed=2, no_exit_share=0.2)
    pred = JunctionExitModel.from_overrides({"hidden": 8, "embed": 4}).predict_classes(data)
    mask = data.features["junction"]["exit_mask"]
    assert pred.probabilities.shape == (200, N_SECTORS) and pred.probabilities.dtype == np.float64
    assert np.all(np.isfinite(pred.probabilities))
    assert np.all(pred.probabilities[~mask] == 0.0)
    some = mask.any(1)
    assert (~some).sum() > 10
    np.testing.assert_allclose(pred.probabilities[some].sum(1), 1.0, atol=1e-12)
    assert np.all(pred.probabilities[~some] == 0.0)
    np.testing.assert_array_equal(pred.mask, mask)


def test_learns_the_exit_most_aligned_with_the_heading(trained):
    assert trained.output is OutputKind.CLASS_PROBABILITIES
    test = junction_data(600, seed=7)
    labels = test.labels["exit_label"]
    m = class_metrics(trained.predict_classes(test), labels)
    assert m["count"] == int(((labels >= 0)).sum())
    # Chance over ~4 available exits is ~0.3; the rule is learnable from one feature per exit.
    assert m["top1_accuracy"] > 0.85 > m["chance_top1_accuracy"] + 0.4, m
    assert m["nll"] < 0.5
    # The heading heuristic is exact here by construction: the test data is what we think it is.
    assert class_metrics(nearest_exit_by_heading(test.features["junction"]), labels)["top1_accuracy"] == 1.0
    assert trained.params["signature"]["outputs"][0]["shape"] == ["batch", N_SECTORS]


def test_onnx_matches_torch_including_a_row_without_exits(trained):
    data = junction_data(64, seed=3, no_exit_share=0.25)
    history, candidates, mask = trained.inputs(data.features)
    assert not mask.all(1).any() and (~mask.any(1)).any()
    (onnx_probs,) = run_onnx(trained.artifacts()["model.onnx"],
                             {"history": history, "candidates": candidates, "mask": mask})
    with torch.no_grad():
        torch_probs = trained.net(torch.from_numpy(history), torch.from_numpy(candidates),
                                  torch.from_numpy(mask)).numpy()
    assert np.all(np.isfinite(onnx_probs))
    np.testing.assert_allclose(onnx_probs, torch_probs, atol=1e-4)
    assert np.all(onnx_probs[~mask.any(1)] == 0.0)


def test_artifacts_round_trip_gives_identical_predictions(trained):
    data = junction_data(100, seed=4)
    fresh = JunctionExitModel.from_overrides(TINY)
    before = fresh.predict_classes(data).probabilities
    fresh.load_artifacts(trained.artifacts())
    after = fresh.predict_classes(data).probabilities
    assert not np.allclose(before, after)
    np.testing.assert_array_equal(after, trained.predict_classes(data).probabilities)


def test_seeded_cpu_fit_is_reproducible_and_the_seed_matters():
    data = junction_data(300, seed=5)
    cfg = {**TINY, "epochs": 2}
    states = []
    for seed in (0, 0, 1):
        model = JunctionExitModel.from_overrides({**cfg, "seed": seed})
        model.fit(data)
        states.append(model.net.state_dict())
    for k in states[0]:
        assert torch.equal(states[0][k], states[1][k]), k
    assert any(not torch.equal(states[0][k], states[2][k]) for k in states[0])


def test_warm_start_only_from_the_same_architecture(trained):
    same = JunctionExitModel.from_overrides({**TINY, "epochs": 1, "learning_rate": 1e-6})
    assert same.warm_start_from(trained)
    assert not JunctionExitModel.from_overrides({**TINY, "hidden": 16}).warm_start_from(trained)
    data = junction_data(300, seed=6)
    same.fit(data)
    assert same.params["warm_started"] is True
    # One epoch at a negligible learning rate keeps the trained model's accuracy.
    acc = class_metrics(same.predict_classes(data), data.labels["exit_label"])["top1_accuracy"]
    assert acc > 0.85


def test_predict_is_refused_and_fit_needs_labels():
    data = junction_data(50, seed=8)
    model = JunctionExitModel.from_overrides(TINY)
    with pytest.raises(ConfigError, match="predict_classes"):
        model.predict(data.features, 30)
    with pytest.raises(ConfigError, match="exit_label"):
        model.fit(TrainingData(data.features, data.future_xy, data.future_valid, 0.1))
    data.labels["exit_label"][:] = Special.NOT_ENOUGH_FUTURE
    with pytest.raises(ConfigError, match="no training row"):
        model.fit(data)


def test_usable_rows_drop_special_labels_and_labels_on_masked_slots():
    mask = np.array([[True, False, True], [True, True, False], [False, False, False], [True, False, False]])
    label = np.array([2, 2, 0, -3])
    np.testing.assert_array_equal(usable_rows(label, mask), [True, False, False, False])


# Five NGSIM Lankershim scenarios sharing no vehicle (as tests/core/labels); the last is held out.
LANKERSHIM = ["USA_Lanker-2_10_T-1", "USA_Lanker-2_16_T-1", "USA_Lanker-2_20_T-1", "USA_Lanker-2_25_T-1",
              "USA_Lanker-2_6_T-1"]
NGSIM_FIT = {"epochs": 10, "batch_size": 128, "max_train_samples": 20_000, "device": "cpu", "seed": 0}


def ngsim_split(ngsim_dir, workdir) -> tuple[TrainingData, TrainingData]:
    """(train, test) from the product's own path: import → annotate_with_features + extract_history,
    whose rows align (both per_track_table); the test split is the held-out last log."""
    from core.features.history import extract_history
    from core.importers.commonroad_scenarios import import_commonroad
    from core.labels import annotate_with_features
    from core.logs.reader import read_log
    from core.logs.tracks import tracks_from_log
    from core.maps.index import MapIndex
    from core.maps.json_format import parse_lane_graph_json

    (area,) = import_commonroad([ngsim_dir / f"{n}.xml.gz" for n in LANKERSHIM], workdir)
    graph = parse_lane_graph_json(area.map_path.read_bytes())
    index = MapIndex(graph)
    logs = []
    for path in area.log_paths:
        log = read_log(path)
        ann = annotate_with_features(path.stem, log, graph, index)
        hist = extract_history(path.stem, tracks_from_log(log))
        assert np.array_equal(hist.timestamps_ns, ann.labels.timestamps_ns)
        assert np.array_equal(hist.obstacle_ids, ann.labels.obstacle_ids)
        logs.append({"history": hist.columns, "junction": ann.exit_features.columns,
                     "lane_sequence": ann.lane_features.columns, "scene": ann.labels.columns})

    def join(parts: list[tuple[int, dict]]) -> TrainingData:
        cat = {sub: {k: np.concatenate([p[sub][k] for _, p in parts]) for k in parts[0][1][sub]}
               for sub in parts[0][1]}
        n = len(cat["scene"]["exit_label"])
        log_index = np.concatenate([np.full(len(p["scene"]["exit_label"]), i) for i, p in parts])
        scene = cat.pop("scene")
        return TrainingData(cat, np.zeros((n, 1, 2)), np.ones((n, 1), bool), 0.1, log_index=log_index, labels=scene)

    indexed = list(enumerate(logs))
    return join(indexed[:-1]), join(indexed[-1:])


@pytest.mark.slow
def test_on_ngsim_lankershim_the_exit_model_beats_the_heading_rule(ngsim_dir, tmp_path):
    train, test = ngsim_split(ngsim_dir, tmp_path)
    model = JunctionExitModel.from_overrides(NGSIM_FIT)
    model.fit(train)
    labels = test.labels["exit_label"]
    learned = class_metrics(model.predict_classes(test), labels)
    rule = class_metrics(nearest_exit_by_heading(test.features["junction"]), labels)
    assert learned["count"] == rule["count"] > 200
    # Measured: learned top-1 1.000, NLL 0.002; the rule 0.976, NLL 0.133 (eps 0.05); chance 0.83 (most
    # rows have one exit). Seeded on CPU, so the comparison is exact, not a flaky race.
    assert learned["top1_accuracy"] >= rule["top1_accuracy"]
    assert learned["nll"] < rule["nll"]
