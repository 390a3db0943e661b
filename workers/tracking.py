"""Experiment tracking in MLflow, optional (docs/api.md, "Experiment tracking").

Where FLEETCAST_MLFLOW_TRACKING_URI is set, every published bundle is recorded as an MLflow run in the
experiment `fleetcast/<area>`: the job's config as params, every model's metrics per horizon, the ONNX
models and the bundle archive as artifacts. The bundle becomes a version of the registered model
`fleetcast-<area>`, and the aliases `stable` and `candidate` follow the area's channels, after every
publish, promotion and rollback. Without the setting nothing is enqueued and nothing changes.

The sync is its own task: a tracking server that is down delays the record (retried with backoff),
never a job or a promotion. It is idempotent: a bundle already recorded is found by its tag.
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path
from typing import Any

from celery import Task

from core.bundles.archive import read_verified_bundle
from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.db import session_scope
from storage.settings import get_settings
from workers.celery_app import celery_app

log = logging.getLogger("fleetcast.workers")
BUNDLE_TAG = "fleetcast.bundle_id"
MAX_PARAM_CHARS = 500


def enqueue_tracking(area_id: str, bundle_id: str | None = None) -> None:
    """Record `bundle_id` (if given) and re-point the channel aliases; nothing without the setting."""
    if get_settings().mlflow_tracking_uri:
        celery_app.send_task("fleetcast.mlflow_sync", (area_id, bundle_id), queue="cpu")


def _transient() -> tuple[type[BaseException], ...]:
    import requests
    from mlflow.exceptions import MlflowException

    return (requests.exceptions.ConnectionError, MlflowException)


@celery_app.task(name="fleetcast.mlflow_sync", bind=True, acks_late=True, max_retries=6)
def mlflow_sync(self: Task, area_id: str, bundle_id: str | None) -> None:
    uri = get_settings().mlflow_tracking_uri
    if not uri:
        return
    try:
        sync(uri, area_id, bundle_id)
    except _transient() as e:
        log.warning("MLflow sync of area %s failed (%s); retrying", area_id, e)
        raise self.retry(exc=e, countdown=min(300, 5 * 2 ** self.request.retries)) from e


def sync(uri: str, area_id: str, bundle_id: str | None) -> None:
    from mlflow import MlflowClient

    client = MlflowClient(tracking_uri=uri, registry_uri=uri)
    with session_scope() as s:
        area = repo.area_by_id(s, area_id)
        name = area.name
        bundle = repo.bundle_by_id(s, bundle_id) if bundle_id else None
        row = None if bundle is None else {"id": bundle.id, "version": bundle.version, "job_id": bundle.job_id,
                                           "archive_key": bundle.archive_key, "report_key": bundle.report_key,
                                           "manifest": bundle.manifest}
        stable = repo.stable_bundle(s, area_id)
        newest = repo.latest_bundle(s, area_id)
        channels = {"stable": None if stable is None else stable.id, "candidate": None if newest is None else newest.id}
    model_name = f"fleetcast-{name}"
    _ensure_registered_model(client, model_name)
    if row is not None and _version_of(client, model_name, row["id"]) is None:
        _record(client, name, model_name, row)
    for alias, target in channels.items():
        version = None if target is None else _version_of(client, model_name, target)
        if version is not None:
            client.set_registered_model_alias(model_name, alias, version)


def _record(client: Any, area: str, model_name: str, bundle: dict[str, Any]) -> None:
    import json

    from mlflow.entities import Metric, Param

    experiment = client.get_experiment_by_name(f"fleetcast/{area}")
    experiment_id = experiment.experiment_id if experiment else client.create_experiment(f"fleetcast/{area}")
    runs = client.search_runs([experiment_id], filter_string=f"tags.`{BUNDLE_TAG}` = '{bundle['id']}'")
    run = runs[0] if runs else client.create_run(experiment_id, run_name=f"job {bundle['job_id']}", tags={
        BUNDLE_TAG: bundle["id"], "fleetcast.job_id": bundle["job_id"], "fleetcast.area": area,
        "fleetcast.bundle_version": str(bundle["version"])})
    run_id = run.info.run_id
    blobs = get_blob_store()
    report = json.loads(blobs.get_bytes(bundle["report_key"]))
    params = [Param(k, v) for k, v in sorted(_flatten(bundle["manifest"].get("config", {})).items())]
    metrics = [Metric(k, v, 0, 0) for k, v in sorted(_metrics(report).items())]
    for i in range(0, len(params), 100):  # MLflow takes at most 100 params per batch
        client.log_batch(run_id, params=params[i:i + 100])
    for i in range(0, len(metrics), 1000):
        client.log_batch(run_id, metrics=metrics[i:i + 1000])
    with tempfile.TemporaryDirectory() as tmp:
        archive = Path(tmp) / f"{area}-v{bundle['version']}.tar"
        archive.write_bytes(blobs.get_bytes(bundle["archive_key"]))
        manifest, files = read_verified_bundle(archive)
        (Path(tmp) / "onnx").mkdir()
        for model, entry in manifest["models"].items():
            path = entry.get("artifacts", {}).get("model.onnx")
            if path is not None:
                (Path(tmp) / "onnx" / f"{model}.onnx").write_bytes(files[path])
        client.log_artifacts(run_id, str(Path(tmp) / "onnx"), "onnx")
        client.log_artifact(run_id, str(archive), "bundle")
    client.set_terminated(run_id)
    client.create_model_version(model_name, source=f"{run.info.artifact_uri}/bundle", run_id=run_id,
                                tags={BUNDLE_TAG: bundle["id"], "fleetcast.bundle_version": str(bundle["version"])})
    log.info("bundle %s of %s recorded in MLflow (run %s)", bundle["id"], area, run_id)


def _ensure_registered_model(client: Any, name: str) -> None:
    from mlflow.exceptions import MlflowException

    try:
        client.get_registered_model(name)
    except MlflowException:
        client.create_registered_model(name, description="Fleetcast bundles of one area; aliases follow its "
                                                          "stable and candidate channels")


def _version_of(client: Any, model_name: str, bundle_id: str) -> str | None:
    for mv in client.search_model_versions(f"name='{model_name}'"):
        if mv.tags.get(BUNDLE_TAG) == bundle_id:
            return mv.version
    return None


def _flatten(config: dict[str, Any], prefix: str = "") -> dict[str, str]:
    out: dict[str, str] = {}
    for k, v in config.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = str(v)[:MAX_PARAM_CHARS]
    return out


def _metrics(report: dict[str, Any]) -> dict[str, float]:
    """`<model>.<overall|moving>.<metric>_<h>s`: every number of the report's trajectory metrics."""
    out: dict[str, float] = {}
    for model, m in report.get("metrics", {}).items():
        for scope in ("overall", "moving"):
            for row in m.get(scope, []) if isinstance(m, dict) else []:
                h = f"{row['horizon_s']:g}s"
                for key, value in row.items():
                    if key != "horizon_s" and isinstance(value, int | float) and not isinstance(value, bool):
                        out[f"{model}.{scope}.{key}_{h}"] = float(value)
    return out
