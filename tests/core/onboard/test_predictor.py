"""The onboard Predictor runs a bundle frame by frame and gives what the evaluation computes offline:
the LSTM through onnxruntime within ONNX parity of the torch model, the Kalman filter exactly, both to
8 s with the shared extension; it imports no torch."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from core.bundles.archive import model_entries, write_bundle
from core.features.history import HistoryConfig, extract_history
from core.logs.tracks import tracks_from_log
from core.models.kalman import KalmanModel
from core.models.lstm.model import LSTMModel
from core.onboard.predictor import HORIZON_STEPS, Predictor
from core.sim import simulate
from tests.core.models.neural_data import arc_rows


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    torch.set_num_threads(1)
    lstm = LSTMModel.from_overrides({"epochs": 2, "hidden": 16, "embed": 8, "batch_size": 64})
    lstm.fit(arc_rows(256, seed=3))
    kalman = KalmanModel()
    d = tmp_path_factory.mktemp("bundle")
    files, entries = model_entries({"lstm": lstm, "kalman": kalman}, d)
    path = d / "b.tar"
    write_bundle(path, {"area": "demo", "version": 1, "models": entries}, files, {"metrics": {}})
    return path, lstm, kalman


def test_frame_by_frame_predictions_match_the_offline_models(bundle):
    path, lstm, kalman = bundle
    log = simulate(41, duration_s=8.0, n_vehicles=8, n_pedestrians=4)
    offline = extract_history("rt", tracks_from_log(log), HistoryConfig())
    predictor = Predictor.from_bundle(path)
    seen = {"lstm": 0, "kalman": 0}
    for i, frame in enumerate(log.frames):
        got = {p.track_id: p for p in predictor.predict(frame)}
        if i % 5:
            continue
        assert set(got) == {o.track_id for o in frame.obstacles}
        rows = np.flatnonzero(offline.timestamps_ns == frame.timestamp_ns)
        feats = {"history": {k: v[rows] for k, v in offline.columns.items()}}
        ref = {"lstm": lstm.predict(feats, HORIZON_STEPS).points, "kalman": kalman.predict(feats, HORIZON_STEPS).points}
        for k, r in enumerate(rows.tolist()):
            p = got[str(offline.obstacle_ids[r])]
            assert p.points.shape == (HORIZON_STEPS, 2)
            # ONNX against torch in float32 (parity 1e-4 in the obstacle frame), through the 8 s extension.
            tol = 1e-3 if p.model == "lstm" else 1e-9
            assert np.abs(p.points - ref[p.model][k]).max() < tol, (p.model, np.abs(p.points - ref[p.model][k]).max())
            seen[p.model] += 1
    # Vehicles go to the LSTM, pedestrians to the Kalman filter (the default dispatch).
    assert seen["lstm"] > 0 and seen["kalman"] > 0


def test_the_predictor_imports_no_torch(bundle):
    path, _, _ = bundle
    code = ("import sys; from core.onboard.predictor import Predictor; from core.sim import simulate; "
            f"p = Predictor.from_bundle({json.dumps(str(path))}); "
            "[p.predict(f) for f in simulate(1, duration_s=3.0, n_vehicles=3, n_pedestrians=1).frames]; "
            "bad = [m for m in ('torch', 'fastapi', 'celery', 'sqlalchemy') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)
