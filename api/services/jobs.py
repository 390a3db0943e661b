"""Job creation, cancel and retry. The request owns the transaction; the chain is enqueued only after
the job's rows are committed, so a worker never sees a job that is not there yet."""

from __future__ import annotations

import math
from collections import Counter

from sqlalchemy.orm import Session

from api.deps import Principal
from api.errors import ApiError, not_found
from api.schemas import JobCreate, JobPublic, StagePublic
from core.errors import ConfigError
from core.pipeline.budget import DataSize, Estimate, estimate_job
from core.pipeline.config import JobConfig, job_config
from core.pipeline.spec import JobSpec
from storage import repositories as repo
from storage import scoped
from storage.models import Area, Job, JobStage, JobStagePart, MapVersion
from storage.scoped import AreaScope
from storage.settings import Settings
from workers.pipeline import BrokerUnavailable, RestartRefused, enqueue_or_fail, restart_job
from workers.stage_registry import per_log_stages, plan_stages


def _split(session: Session, scope: AreaScope, area: Area, body: JobCreate) -> tuple[list[str], list[str]]:
    # Named logs are read by id: a job's cost to create does not grow with the area's other logs.
    if body.log_ids is not None:
        chosen = list(body.log_ids)
    else:
        valid = repo.list_logs(session, area.id, status="valid")
        chosen = [r.id for r in sorted(valid, key=lambda r: r.sha256)]
    rows = scoped.logs(session, scope, area.id, list(chosen) + list(body.eval_log_ids or []))
    for log_id in list(chosen) + list(body.eval_log_ids or []):
        row = rows.get(log_id)
        if row is None:
            raise ApiError(422, "invalid_job", f"log {log_id!r} is not a log of area {area.name!r}")
        if row.status != "valid":
            raise ApiError(422, "invalid_job", f"log {log_id!r} is {row.status}, not valid"
                           + (f": {row.reason}" if row.reason else ""))
    if body.eval_log_ids is not None:
        eval_ids = list(dict.fromkeys(body.eval_log_ids))
        train_ids = [i for i in chosen if i not in set(eval_ids)]
    else:
        ordered = sorted(dict.fromkeys(chosen), key=lambda i: rows[i].sha256)
        n_eval = max(1, math.ceil(len(ordered) * body.eval_fraction)) if len(ordered) > 1 else 0
        train_ids, eval_ids = ordered[: len(ordered) - n_eval], ordered[len(ordered) - n_eval:]
    if not train_ids or not eval_ids:
        n_valid = repo.count_logs(session, area.id, "valid")
        raise ApiError(422, "invalid_job", f"a job needs at least one training and one held-out log; "
                       f"area {area.name!r} has {n_valid} valid log(s) and this split gives "
                       f"{len(train_ids)} for training and {len(eval_ids)} for evaluation")
    return train_ids, eval_ids


def _stages(requested: list[str] | None) -> list[str]:
    try:
        return plan_stages(requested)
    except ConfigError as e:
        raise ApiError(422, "invalid_job", e.message) from e


def _warm_start(session: Session, scope: AreaScope, body: JobCreate) -> str | None:
    if body.warm_start_bundle_id is None:
        return None
    found = scoped.bundle(session, scope, body.warm_start_bundle_id)
    if found is None:
        raise not_found("bundle", body.warm_start_bundle_id)
    return found[0].id


# A base job's other areas bring at most this many logs: every one is annotated and read in training.
MAX_BASE_LOGS = 2000


def _base_logs(session: Session, scope: AreaScope, area: Area, body: JobCreate) -> tuple[dict[str, str | None],
                                                                                       list[str]]:
    """The valid logs of the base areas, each with its own area's latest map version, and those areas' ids."""
    logs: dict[str, str | None] = {}
    area_ids: list[str] = []
    for name in dict.fromkeys(body.base_areas or []):
        base = scoped.area(session, scope, name)
        if base is None:
            raise not_found("area", name)
        if base.id == area.id:
            raise ApiError(422, "invalid_job", f"base area {name!r} is the job's own area: its logs are in the job "
                                               "already")
        latest = repo.latest_map(session, base.id)
        valid = sorted(repo.list_logs(session, base.id, status="valid"), key=lambda r: r.sha256)
        if not valid:
            raise ApiError(422, "invalid_job", f"base area {name!r} has no valid logs")
        logs.update({r.id: latest.id if latest else None for r in valid})
        area_ids.append(base.id)
    if len(logs) > MAX_BASE_LOGS:
        raise ApiError(422, "invalid_job", f"the base areas hold {len(logs)} valid logs; a job takes at most "
                                           f"{MAX_BASE_LOGS} of theirs")
    return logs, area_ids


def _job_map(session: Session, area: Area) -> MapVersion | None:
    """The newest valid map version. A newer upload still being validated would be silently passed over,
    so the job waits for it: 409 until it is decided."""
    newest = repo.newest_map_version(session, area.id)
    if newest is not None and newest.status in ("received", "validating"):
        raise ApiError(409, "map_pending", f"map version {newest.version} of area {area.name!r} is still being "
                                           "validated; start the job once it is valid or rejected",
                       version=newest.version, map_status=newest.status)
    return repo.latest_map(session, area.id)


def _samples(stats: dict | None) -> dict[str, int]:
    """Obstacle samples by type of one log, from its validation stats. Logs validated before the stats
    counted them give an upper bound: every track present in every frame."""
    stats = stats or {}
    if "samples_by_type" in stats:
        return dict(stats["samples_by_type"])
    return {t: n * int(stats.get("frames", 0)) for t, n in (stats.get("obstacles_by_type") or {}).items()}


def _log_stats(session: Session, scope: AreaScope, area: Area, ids: list[str],
               base_area_ids: list[str]) -> dict[str, dict | None]:
    """Validation stats of the job's logs: its own area's through the scope, the base areas' (already in
    scope: they came through scoped.area) by area."""
    stats = {r.id: r.stats for r in scoped.logs(session, scope, area.id, ids).values()}
    for base_id in base_area_ids:
        stats.update({r.id: r.stats for r in repo.list_logs(session, base_id, status="valid")})
    return stats


def _within_budget(settings: Settings, area: Area, cfg: JobConfig, stages: list[str], train_ids: list[str],
                   eval_ids: list[str], stats: dict[str, dict | None], has_map: bool) -> Estimate:
    """The job's compute estimate (core/pipeline/budget.py); 422 naming it and the limit when it is past
    the area's budget, or when a training batch would not fit the memory limit."""
    data = DataSize(sum((Counter(_samples(stats.get(i))) for i in train_ids), Counter()),
                    sum((Counter(_samples(stats.get(i))) for i in eval_ids), Counter()), has_map)
    estimate = estimate_job(cfg, stages, data)
    budget_h = area.job_budget_hours if area.job_budget_hours is not None else settings.job_budget_hours
    hours = estimate.seconds / 3600
    if budget_h > 0 and hours > budget_h:
        top = estimate.largest()
        scope = "area's" if area.job_budget_hours is not None else "service's"
        raise ApiError(422, "over_budget", f"the job's compute estimate is {hours:,.1f} worker-hours, past the "
                       f"{scope} budget of {budget_h:g} h; the largest part is {top.stage} {top.what}: "
                       f"{top.seconds / 3600:,.1f} h ({top.why}). Lower it in the job's config, or raise the "
                       "budget (docs/api.md, \"Compute budget\")",
                       estimate_hours=round(hours, 2), budget_hours=budget_h, largest=top.as_dict())
    gib = estimate.peak_batch_bytes / 2**30
    if settings.job_batch_memory_gib > 0 and gib > settings.job_batch_memory_gib:
        raise ApiError(422, "over_budget", f"model {estimate.peak_batch_model}'s training batch would hold about "
                       f"{gib:,.1f} GiB of activations, past the limit of {settings.job_batch_memory_gib:g} GiB; "
                       "lower its batch_size or raster_px", model=estimate.peak_batch_model,
                       estimate_gib=round(gib, 2), limit_gib=settings.job_batch_memory_gib)
    return estimate


def create_job(session: Session, settings: Settings, area: Area, body: JobCreate, principal: Principal) -> Job:
    if "onboard" in body.config and principal.role != "admin":
        # What vehicles run is chosen by the job's own report; overriding that choice is an admin's call.
        raise ApiError(403, "forbidden", "only an admin key may set the onboard dispatch (config.onboard)")
    stages = _stages(body.stages)
    warm = _warm_start(session, principal.scope, body)
    cfg = job_config(body.models, body.config)
    latest_map = _job_map(session, area)
    train_ids, eval_ids = _split(session, principal.scope, area, body)
    base_logs, base_area_ids = _base_logs(session, principal.scope, area, body)
    stats = _log_stats(session, principal.scope, area, [*train_ids, *eval_ids], base_area_ids)
    estimate = _within_budget(settings, area, cfg, stages, [*train_ids, *base_logs], eval_ids, stats,
                              latest_map is not None)
    spec = JobSpec(tuple(train_ids) + tuple(base_logs), tuple(eval_ids), tuple(stages), cfg.as_dict(),
                   latest_map.id if latest_map else None, warm, base_logs=base_logs,
                   base_area_ids=tuple(base_area_ids), estimate=estimate.as_dict())
    job = Job(area_id=area.id, state="queued", run=1, spec=spec.as_dict())
    job.stages = [JobStage(name=name, position=i) for i, name in enumerate(stages)]
    session.add(job)
    session.flush()
    fanned_out = {st.name for st in per_log_stages()}
    session.add_all(JobStagePart(job_id=job.id, stage=name, log_id=log_id)
                    for name in stages if name in fanned_out for log_id in spec.log_ids)
    session.commit()
    _enqueue(session, job, stages, settings)
    return job


def cancel_job(session: Session, job: Job) -> Job:
    if not repo.set_job_state(session, job.id, "cancelled", reason="cancelled by request",
                              only_from=("queued", "running")):
        session.refresh(job)
        raise ApiError(409, "conflict", f"job is {job.state}; only queued or running jobs can be cancelled")
    for st in job.stages:
        if st.state in ("queued", "running"):
            st.state = "cancelled"
    session.commit()
    session.refresh(job)
    return job


def retry_job(session: Session, settings: Settings, job: Job) -> Job:
    try:
        return restart_job(session, job, settings)
    except RestartRefused as e:
        raise ApiError(409, "conflict", e.message) from e
    except BrokerUnavailable as e:
        raise ApiError(503, "broker_unavailable", e.message) from e


def _enqueue(session: Session, job: Job, stages: list[str], settings: Settings) -> None:
    try:
        enqueue_or_fail(session, job, stages, settings)
    except BrokerUnavailable as e:
        raise ApiError(503, "broker_unavailable", e.message) from e


def job_public(job: Job, area_name: str) -> JobPublic:
    stages = []
    for st in job.stages:
        pub = StagePublic.model_validate(st)
        if st.started_at and st.finished_at:
            pub.duration_s = (st.finished_at - st.started_at).total_seconds()
        stages.append(pub)
    progress = sum(st.progress for st in job.stages) / max(1, len(job.stages))
    spec = JobSpec.from_dict(job.spec)
    return JobPublic(
        id=job.id, area=area_name, state=job.state, reason=job.reason, run=job.run, progress=progress,
        stages=stages,
        train_log_ids=list(spec.train_log_ids), eval_log_ids=list(spec.eval_log_ids), models=spec.models,
        bundle_id=job.bundle_id, created_at=job.created_at,
        estimate_hours=None if spec.estimate is None else spec.estimate["hours"],
        started_at=job.started_at, finished_at=job.finished_at,
    )
