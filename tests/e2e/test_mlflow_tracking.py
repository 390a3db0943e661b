"""Optional MLflow tracking (workers/tracking.py) against a real tracking server started here: each job's
bundle is a run with its config, metrics and ONNX models, and a registered model version whose aliases
follow the area's channels through publishes and a rollback. Without the setting nothing is sent."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from api.cli.client import FleetcastClient
from tests.api.conftest import GEOFENCE
from tests.support import free_port, start_service, stop, straight_line_log, wait_for, wait_http_ready

pytestmark = [pytest.mark.slow]
TINY = {"models": ["constant_velocity", "lstm"],
        "config": {"models": {"lstm": {"epochs": 1, "hidden": 8, "embed": 4, "max_train_samples": 64}}}}


def _mlflow_server(tmp: Path) -> tuple[subprocess.Popen, str]:
    port = free_port()
    exe = str(Path(sys.executable).parent / "mlflow")
    proc = subprocess.Popen([exe, "server", "--backend-store-uri", f"sqlite:///{tmp / 'mlflow.db'}",
                             "--artifacts-destination", str(tmp / "mlflow-artifacts"), "--host", "127.0.0.1",
                             "--port", str(port), "--workers", "1"],
                            stdout=open(tmp / "mlflow.log", "wb"), stderr=subprocess.STDOUT, start_new_session=True)
    url = f"http://127.0.0.1:{port}"

    def healthy() -> bool:
        try:
            return httpx.get(f"{url}/health", timeout=2).status_code == 200
        except httpx.HTTPError:
            return False

    wait_for(healthy, 120, "the MLflow tracking server")
    return proc, url


def test_bundles_become_runs_and_model_versions_whose_aliases_follow_the_channels(tmp_path):
    from mlflow import MlflowClient

    mlflow_proc, mlflow_url = _mlflow_server(tmp_path)
    home = tmp_path / "home"
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env.update({"FLEETCAST_HOME_DIR": str(home), "FLEETCAST_MLFLOW_TRACKING_URI": mlflow_url})
    port = free_port()
    service = start_service(env, port, tmp_path / "service.log")
    try:
        url = f"http://127.0.0.1:{port}"
        wait_http_ready(url, service, tmp_path / "service.log")
        key = wait_for(lambda: (home / "admin-key.txt").exists() and (home / "admin-key.txt").read_text().strip(),
                       30, "admin key")
        c = FleetcastClient(url, key)
        c.ensure_area("tracked", GEOFENCE, (34.14, -118.36))
        ids = [c.upload_log("tracked", straight_line_log(tmp_path / f"t{i}.mcap", n_tracks=3 + i, seconds=14.0,
                                                         road_test_id=f"rt-t{i}"))["id"] for i in range(3)]
        c.wait_logs("tracked", ids)
        bundles = []
        for _ in range(2):
            job = c.follow_job(c.start_job("tracked", log_ids=ids, **TINY)["id"], timeout_s=600)
            assert job["state"] == "succeeded", job
            bundles.append(job["bundle_id"])
        ml = MlflowClient(mlflow_url, mlflow_url)
        name = "fleetcast-tracked"

        def versions() -> dict[str, str]:
            try:
                return {mv.tags.get("fleetcast.bundle_id"): mv.version for mv in
                        ml.search_model_versions(f"name='{name}'")}
            except Exception:  # noqa: BLE001 - not registered yet
                return {}

        by_bundle = wait_for(lambda: (v := versions()) and set(bundles) <= set(v) and v, 120, "both model versions")

        def alias(channel: str) -> str | None:
            try:
                return ml.get_model_version_by_alias(name, channel).version
            except Exception:  # noqa: BLE001 - not set yet
                return None

        stable = httpx.get(f"{url}/v1/areas/tracked/bundles/latest", headers={"Authorization": f"Bearer {key}"}).json()
        wait_for(lambda: alias("candidate") == by_bundle[bundles[1]] and alias("stable") == by_bundle[stable["id"]],
                 120, "the aliases to follow the channels")
        # The run of the first bundle: its config as params, metrics per model and horizon, ONNX and bundle.
        run = ml.get_run(ml.get_model_version(name, by_bundle[bundles[0]]).run_id)
        assert run.data.tags["fleetcast.bundle_id"] == bundles[0]
        assert run.data.params["model_overrides.lstm.epochs"] == "1"
        assert run.data.metrics["constant_velocity.overall.ade_m_3s"] >= 0.0
        assert "lstm.moving.fde_m_1s" in run.data.metrics
        onnx = [a.path for a in ml.list_artifacts(run.info.run_id, "onnx")]
        assert "onnx/lstm.onnx" in onnx
        assert [a.path for a in ml.list_artifacts(run.info.run_id, "bundle")] == ["bundle/tracked-v1.tar"]
        # A rollback by hand moves the stable alias too.
        r = httpx.post(f"{url}/v1/areas/tracked/bundles/rollback", headers={"Authorization": f"Bearer {key}"},
                       json={"reason": "test", "bundle_id": bundles[0] if stable["id"] == bundles[1] else bundles[1]})
        assert r.status_code == 200, r.text
        wait_for(lambda: alias("stable") == by_bundle[r.json()["id"]], 120, "the stable alias to follow the rollback")
    finally:
        stop(service)
        stop(mlflow_proc)


def test_without_the_setting_nothing_is_enqueued(monkeypatch):
    from storage.settings import get_settings
    from workers import tracking

    sent = []
    monkeypatch.setattr(tracking.celery_app, "send_task", lambda *a, **k: sent.append((a, k)))
    monkeypatch.delenv("FLEETCAST_MLFLOW_TRACKING_URI", raising=False)
    get_settings.cache_clear()
    tracking.enqueue_tracking("area", "bundle")
    assert sent == []
    monkeypatch.setenv("FLEETCAST_MLFLOW_TRACKING_URI", "http://127.0.0.1:1")
    get_settings.cache_clear()
    try:
        tracking.enqueue_tracking("area", "bundle")
    finally:
        get_settings.cache_clear()
    assert sent == [(("fleetcast.mlflow_sync", ("area", "bundle")), {"queue": "cpu"})]
