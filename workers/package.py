"""The package stage: one bundle per job, versioned per area, strictly increasing."""

from __future__ import annotations

import json
import tempfile
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from sqlalchemy.exc import IntegrityError

from core import __version__ as code_version
from core.bundles.archive import canonical_json, model_entries, sha256_file, write_bundle
from core.errors import BundleError
from core.evaluation.promotion import PromotionConfig, compare
from core.labels import label_statistics
from core.maps.json_format import dump_lane_graph_json
from core.onboard.dispatch import served
from core.pipeline.spec import JobSpec
from core.trajectory.cost import APOLLO_DEFAULT
from storage import artifact_keys
from storage import repositories as repo
from storage.db import session_scope
from storage.models import Bundle
from storage.raster_cache import static_layer
from storage.settings import get_settings
from storage.signing_keys import signing_key
from workers.context import AreaMap, StageContext
from workers.feature_stages import scene_tables
from workers.model_store import load_models
from workers.progress import JobCancelled
from workers.stage_registry import per_log_stages
from workers.tracking import enqueue_tracking
from workers.training_data import RASTER_CONFIG


def _report(ctx: StageContext, version: int, created: str) -> dict[str, Any]:
    _, tuned = load_models(ctx.blobs, ctx.models_prefix("tune"))
    evaluation = json.loads(ctx.blobs.get_bytes(ctx.evaluation_key()))
    with session_scope() as s:
        stages = {st.name: dict(st.counters or {}) for st in repo.job_by_id(s, ctx.job_id).stages}

    def logs(refs):  # noqa: ANN001, ANN202
        return [{"id": r.id, "sha256": r.sha256, "road_test_id": r.road_test_id} for r in refs]

    return {
        "area": ctx.area_name,
        "bundle_version": version,
        "job_id": ctx.job_id,
        "created": created,
        "code_version": code_version,
        "split": {"by": "log", "train_logs": logs(ctx.train_logs), "eval_logs": logs(ctx.eval_logs),
                  **({"base_areas": _area_names(ctx.spec.base_area_ids),
                      "base_logs": len(ctx.spec.base_logs)} if ctx.spec.base_logs else {})},
        "annotation": {st.counter: stages.get(st.name, {}).get(st.counter) for st in per_log_stages()},
        "labels": _label_report(ctx),
        "evaluation": {"windows": evaluation["windows"], "stride_steps": ctx.cfg.evaluation.stride_steps,
                       "horizons_s": list(ctx.cfg.evaluation.horizons_s)},
        "metrics": evaluation["metrics"],
        "zero_shot": evaluation.get("zero_shot"),
        "training": {"samples": tuned.get("samples"), "fit": tuned.get("fit", {}),
                     "windows": {"stride_steps": ctx.cfg.training.stride_steps,
                                 "min_history_points": ctx.cfg.training.min_history_points}},
        "tuning": tuned.get("tuning", {}),
        "config": ctx.cfg.as_dict(),
    }


def _area_names(area_ids: tuple[str, ...]) -> list[str]:
    with session_scope() as s:
        return [getattr(repo.area_by_id(s, i), "name", i) for i in area_ids]


def _samples(ctx: StageContext) -> tuple[bytes | None, dict[str, Any] | None]:
    """The evaluation's sample predictions and the report's note of them; none for a job evaluated
    before samples were recorded. They stay out of the archive: vehicles never need them."""
    key = ctx.samples_key()
    if not ctx.blobs.exists(key):
        return None, None
    data = ctx.blobs.get_bytes(key)
    doc = json.loads(data)
    return data, {"format": doc["format"], "windows": len(doc["samples"]), "horizon_s": doc["horizon_s"],
                  "missing": doc["missing"]}


def _promotion(ctx: StageContext, report: dict[str, Any], dispatch: dict[str, list[str]]) -> dict[str, Any]:
    """Whether this bundle replaces the area's stable one (core/evaluation/promotion.py): its models,
    and the dispatch its manifest carries, against the stable bundle's on this job's held-out rows."""
    with session_scope() as s:
        stable = repo.stable_bundle(s, ctx.area_id)
        stable_ref = None if stable is None else (stable.id, stable.version)
        trained = None if stable is None else _how_trained(repo.job_by_id(s, stable.job_id))
        stable_dispatch = None if stable is None else ((stable.manifest or {}).get("onboard") or {}).get("dispatch")
    if stable_ref is None:
        return {"promote": True, "reason": "the first bundle of the area", "stable_bundle_id": None}
    key = ctx.stable_key(stable_ref[0])
    if not ctx.blobs.exists(key):
        return {"promote": False, "stable_bundle_id": stable_ref[0],
                "reason": f"v{stable_ref[1]} became stable after this job was evaluated, so the two were not "
                          "compared on the same rows: promote by hand or retry the job's evaluate stage"}
    comparison = json.loads(ctx.blobs.get_bytes(key))
    settings = get_settings()
    cfg = PromotionConfig(relative_tolerance=settings.promotion_relative_tolerance,
                          absolute_tolerance_m=settings.promotion_absolute_tolerance_m,
                          min_behaviour_count=settings.promotion_min_behaviour_count)
    new_served = served(dispatch, report["metrics"])
    stable_served = None if stable_dispatch is None else served(stable_dispatch, comparison["metrics"])
    decision = compare(report["metrics"], comparison["metrics"], cfg, new_served, stable_served)
    return {"promote": decision.promote, "reason": decision.reason, "comparisons": decision.compared,
            "stable_bundle_id": stable_ref[0], "stable_version": stable_ref[1], "stable_trained": trained,
            "stable_metrics": comparison["metrics"], "dispatched": new_served, "stable_dispatched": stable_served}


def _how_trained(job: Any) -> str:
    """From scratch (this area's logs, no warm start), warm-started, or a base job (several areas): what
    the report's adaptation table may call the stable bundle."""
    spec = JobSpec.from_dict(job.spec) if job is not None else None
    if spec is None:
        return "unknown"
    if spec.base_logs:
        return "base job"
    return "warm-started" if spec.warm_start_bundle_id else "from scratch"


def _label_report(ctx: StageContext) -> dict[str, Any]:
    tables = scene_tables(ctx)
    if tables is None:
        return {"skipped": "the area had no map when the job started: only future trajectories were labelled"}
    return label_statistics(tables)


def _metrics_summary(report: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for model, res in report["metrics"].items():
        if "overall" in res:
            out[model] = {f"{m['horizon_s']:g}s": {"ade_m": m["ade_m"], "fde_m": m["fde_m"], "count": m["count"]}
                          for m in res["overall"]}
        elif "model" in res:
            out[model] = {k: res["model"].get(k) for k in ("top1_accuracy", "nll", "count")}
    return out


MAP_PATH = "map.json"


def _trajectory_cost(ctx: StageContext, tuned: dict[str, Any]) -> dict[str, Any]:
    """The cost weights vehicles rank generated trajectories with: the area's tuned θ where the tune
    stage learned one, else Apollo's defaults, saying which (docs/bundle-format.md)."""
    generation = ctx.cfg.as_dict()["generation"]
    if "weights" in tuned:
        return {"source": "tuned", "weights": tuned["weights"], "theta": tuned["theta"],
                "temperature": tuned["temperature"], "identifiable": tuned["identifiable"],
                "datums": tuned["datums"]["used"], "generation": generation}
    return {"source": "default", "weights": APOLLO_DEFAULT.as_dict(), "reason": tuned.get("skipped", "not tuned"),
            "generation": generation}


RASTER_LAYER_PATH = "raster/static_layer.bin"


def _raster_entry(ctx: StageContext, models: dict, amap: AreaMap | None,
                  files: dict[str, bytes]) -> dict[str, Any] | None:
    """The static layer the semantic-map models were trained on, with its config: the vehicle crops the
    same pixels instead of re-drawing the map (docs/bundle-format.md)."""
    if not any("semantic_map" in m.consumes for m in models.values()):
        return None
    config = RASTER_CONFIG
    files[RASTER_LAYER_PATH] = static_layer(ctx.blobs, amap.sha256, amap.graph, config).to_bytes()
    return {"static_layer": RASTER_LAYER_PATH, "config": config.as_dict()}


def _onboard(ctx: StageContext, report: dict[str, Any]) -> dict[str, Any]:
    """The dispatch the vehicles run: the job's lists, ordered by its own report where it asks for
    that (core.onboard.dispatch, DispatchConfig.ranked)."""
    dispatch, rule = ctx.cfg.onboard.ranked(report["metrics"])
    return {"dispatch": dispatch.as_dict(), "rule": rule}


def _discard(ctx: StageContext, archive_key: str, report_key: str) -> None:
    """Remove artifacts of a bundle that was never published, so nothing is left orphaned."""
    for key in (archive_key, report_key, artifact_keys.bundle_samples(report_key),
                artifact_keys.bundle_signature(archive_key)):
        ctx.blobs.delete(key)


def package(ctx: StageContext) -> tuple[str | None, dict[str, Any]]:
    with session_scope() as s:
        existing = repo.bundle_for_job(s, ctx.job_id)
        if existing is not None:
            return existing.archive_key, {"bundle_id": existing.id, "version": existing.version, "reused": True}
    models, tuned = load_models(ctx.blobs, ctx.models_prefix("tune"))
    trajectory_cost = _trajectory_cost(ctx, tuned.get("tuning", {}).get("trajectory_cost", {}))
    for _attempt in range(5):
        with session_scope() as s:
            version = repo.next_bundle_version(s, ctx.area_id)
        now = datetime.now(UTC)
        created = now.isoformat()
        expires = (now + timedelta(days=get_settings().bundle_lifetime_days)).isoformat()
        report = _report(ctx, version, created)
        samples, report["samples"] = _samples(ctx)
        onboard = _onboard(ctx, report)
        promotion = _promotion(ctx, report, onboard["dispatch"])
        report["promotion"] = promotion
        with tempfile.TemporaryDirectory() as tmp:
            files, entries = model_entries(models, Path(tmp))
            amap = ctx.area_map()
            map_entry = raster_entry = None
            if amap is not None:
                # The map the job was trained on travels with its models: the onboard generator and
                # rasterizer need the same lanes (docs/bundle-format.md).
                files[MAP_PATH] = dump_lane_graph_json(amap.graph)
                map_entry = {"path": MAP_PATH, "format": "fleetcast-json",
                             "map_version_id": ctx.spec.map_version_id, "source_sha256": amap.sha256}
            raster_entry = _raster_entry(ctx, models, amap, files)
            manifest = {
                "area": ctx.area_name, "version": version, "created": created, "expires": expires,
                "code_version": code_version,
                "job_id": ctx.job_id,
                "training_logs": [{"id": r.id, "sha256": r.sha256} for r in ctx.train_logs],
                "eval_logs": [{"id": r.id, "sha256": r.sha256} for r in ctx.eval_logs],
                "models": entries, "trajectory_cost": trajectory_cost, "map": map_entry, "raster": raster_entry,
                "onboard": onboard,
                "config": ctx.cfg.as_dict(), "metrics_summary": _metrics_summary(report),
            }
            archive = Path(tmp) / "bundle.tar"
            key = signing_key()
            manifest = write_bundle(archive, manifest, files, report, signing_key=key)
            sha, size = sha256_file(archive), archive.stat().st_size
            # Keyed by content: a racing twin of this task can never overwrite the archive a row points at.
            archive_key = artifact_keys.bundle_archive(ctx.area_id, sha)
            report_key = artifact_keys.bundle_report(ctx.area_id, sha)
            ctx.blobs.put_bytes(report_key, canonical_json(report))
            if samples is not None:
                ctx.blobs.put_bytes(artifact_keys.bundle_samples(report_key), samples)
            # The manifest's signature beside the archive, for the API's latest endpoint (Ed25519 is
            # deterministic: these are the bytes of the archive's manifest.sig).
            signature = canonical_json(key.sign(canonical_json(manifest)))
            ctx.blobs.put_bytes(artifact_keys.bundle_signature(archive_key), signature)
            ctx.blobs.put_file(archive_key, archive)
        try:
            with session_scope() as s:
                row = Bundle(area_id=ctx.area_id, version=version, job_id=ctx.job_id, archive_key=archive_key,
                             report_key=report_key, sha256=sha, size_bytes=size, manifest=manifest)
                s.add(row)
                s.flush()
                # Publishing and the job check are one transaction: a job cancelled meanwhile gets no bundle.
                if not repo.set_job_bundle(s, ctx.job_id, ctx.run, row.id):
                    raise JobCancelled("job was cancelled before its bundle was published", job=ctx.job_id)
                # Every bundle is a candidate; it becomes stable only if it is no worse than the stable one.
                repo.record_channel_event(s, ctx.area_id, row.id, "candidate", "published", "new bundle")
                current = repo.stable_bundle(s, ctx.area_id)
                if (current.id if current is not None else None) != promotion["stable_bundle_id"]:
                    # Another bundle became stable while this one was packaged: it was not compared with it.
                    promotion = {**promotion, "promote": False,
                                 "reason": "the stable bundle changed while this one was packaged; promote by hand "
                                           "or retry"}
                if promotion["promote"]:
                    repo.record_channel_event(s, ctx.area_id, row.id, "stable", "auto_promoted", promotion["reason"])
                else:
                    repo.record_channel_event(s, ctx.area_id, row.id, "candidate", "kept_candidate",
                                              promotion["reason"])
                bundle_id = row.id
            enqueue_tracking(ctx.area_id, bundle_id)  # after the commit, so the task finds the bundle
            return archive_key, {"bundle_id": bundle_id, "version": version, "sha256": sha}
        except JobCancelled:
            _discard(ctx, archive_key, report_key)
            raise
        except IntegrityError:
            _discard(ctx, archive_key, report_key)
            with session_scope() as s:
                existing = repo.bundle_for_job(s, ctx.job_id)
                if existing is not None:  # a redelivered twin of this task finished first
                    return existing.archive_key, {"bundle_id": existing.id, "version": existing.version}
            # Another job of this area took the version; build again with the next one.
    raise BundleError("could not allocate a bundle version after 5 attempts", area=ctx.area_name)
