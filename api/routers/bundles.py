"""Bundles: what vehicles pull. `latest` carries an ETag and answers If-None-Match with 304."""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta
from typing import Annotated, Literal

from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.responses import StreamingResponse

from api.deps import Principal, PrincipalDep, SessionDep, SettingsDep, visible_area
from api.errors import ApiError, not_found
from api.pagination import PageDep
from api.schemas import BundlePublic, ChannelEventPublic, PromoteRequest, RollbackRequest, SigningKeyPublic
from core.bundles.signing import ALGORITHM
from core.bundles.verify import signed_latest
from storage import artifact_keys, scoped
from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.models import Bundle
from storage.signing_keys import rotation_records, signing_key
from workers.tracking import enqueue_tracking

area_router = APIRouter(prefix="/v1/areas/{area}/bundles", tags=["bundles"])
router = APIRouter(prefix="/v1/bundles", tags=["bundles"])
keys_router = APIRouter(prefix="/v1/signing-keys", tags=["bundles"])


def _public(request: Request, bundle: Bundle, area_name: str, latest: dict | None = None,
            session=None) -> BundlePublic:  # noqa: ANN001 - the request's Session
    blobs = get_blob_store()
    channel, promotion = "candidate", None
    if session is not None:
        stable = repo.stable_bundle(session, bundle.area_id)
        channel = "stable" if stable is not None and stable.id == bundle.id else "candidate"
        event = repo.promotion_of(session, bundle.id)
        promotion = None if event is None else {"action": event.action, "reason": event.reason,
                                                "actor": event.actor, "at": event.at.isoformat()}
    sig_key = artifact_keys.bundle_signature(bundle.archive_key)
    signature = json.loads(blobs.get_bytes(sig_key)) if blobs.exists(sig_key) else None
    return BundlePublic(
        id=bundle.id, area=area_name, version=bundle.version, job_id=bundle.job_id, sha256=bundle.sha256,
        size_bytes=bundle.size_bytes, created_at=bundle.created_at, manifest=bundle.manifest,
        archive_url=str(request.url_for("bundle_archive", bundle_id=bundle.id)),
        report_url=str(request.url_for("bundle_report", bundle_id=bundle.id)),
        manifest_signature=signature, latest=latest, channel=channel, promotion=promotion,
    )


def _etag(bundle: Bundle) -> str:
    return f'"{bundle.sha256}"'


def _matches(if_none_match: str, etag: str) -> bool:
    """RFC 9110 weak comparison: `W/` prefixes (which proxies add) are ignored and `*` matches any."""
    tags = [t.strip() for t in if_none_match.split(",")]
    return "*" in tags or etag in [t[2:] if t.startswith("W/") else t for t in tags]


@area_router.get("", response_model=list[BundlePublic])
def list_bundles(area: str, request: Request, response: Response, session: SessionDep, principal: PrincipalDep,
                 page: PageDep) -> list[BundlePublic]:
    """The area's bundles, newest first, a page at a time (api/pagination.py)."""
    row_area = visible_area(session, principal, area)
    rows = page.cut(repo.list_bundles(session, row_area.id, page.fetch(), page.after), request, response)
    return [_public(request, b, row_area.name, session=session) for b in rows]


@area_router.get("/latest", response_model=BundlePublic,
                 responses={304: {"description": "The caller's bundle (If-None-Match) is still the latest"}})
def latest_bundle(
    area: str, request: Request, response: Response, session: SessionDep, principal: PrincipalDep,
    settings: SettingsDep, if_none_match: Annotated[str | None, Header()] = None,
    channel: Annotated[Literal["stable", "candidate"], Query(
        description="stable (default): what vehicles run; candidate: the newest bundle, promoted or not")] = "stable",
) -> BundlePublic | Response:
    row_area = visible_area(session, principal, area)
    pick = repo.stable_bundle if channel == "stable" else repo.latest_bundle
    bundle = pick(session, row_area.id)
    if bundle is None:
        raise not_found(f"{channel} bundle of area", area)
    etag = _etag(bundle)
    if if_none_match and _matches(if_none_match, etag):
        return Response(status_code=304, headers={"ETag": etag})
    response.headers["ETag"] = etag
    # Signed per request and short-lived: a replayed old answer cannot hold a vehicle on an old bundle
    # for longer than latest_lifetime_s (core/bundles/verify.py).
    latest = signed_latest(signing_key(), row_area.name, bundle.version, bundle.sha256, datetime.now(UTC),
                           timedelta(seconds=settings.latest_lifetime_s), channel, bundle.size_bytes)
    return _public(request, bundle, row_area.name, latest, session)


def _visible_bundle(session, principal: Principal, bundle_id: str) -> tuple[Bundle, str]:  # noqa: ANN001
    found = scoped.bundle(session, principal.scope, bundle_id)
    if found is None:
        raise not_found("bundle", bundle_id)
    return found[0], found[1].name


@area_router.get("/channels", response_model=list[ChannelEventPublic])
def channel_history(area: str, session: SessionDep, principal: PrincipalDep) -> list[ChannelEventPublic]:
    """Append-only: which bundle was published, promoted, kept as a candidate or rolled back, when and why."""
    row_area = visible_area(session, principal, area)
    versions = {b.id: b.version for b in repo.list_bundles(session, row_area.id)}
    return [ChannelEventPublic(seq=e.seq, bundle_id=e.bundle_id, version=versions[e.bundle_id], channel=e.channel,
                               action=e.action, reason=e.reason, actor=e.actor, at=e.at)
            for e in repo.channel_history(session, row_area.id)]


@area_router.post("/{bundle_id}/promote", response_model=BundlePublic)
def promote(area: str, bundle_id: str, body: PromoteRequest, request: Request, session: SessionDep,
            principal: PrincipalDep) -> BundlePublic:
    """Make a bundle of the area stable by hand (admin), whatever the automatic comparison said."""
    principal.require("admin")
    row_area = visible_area(session, principal, area)
    found = scoped.bundle(session, principal.scope, bundle_id, row_area.id)
    if found is None:
        raise not_found("bundle", bundle_id)
    bundle = found[0]
    _require_installable(bundle)
    repo.record_channel_event(session, row_area.id, bundle.id, "stable", "promoted", body.reason, principal.key_id)
    session.commit()
    enqueue_tracking(row_area.id)  # after the commit: the MLflow aliases follow the channels
    return _public(request, bundle, row_area.name, session=session)


@area_router.post("/rollback", response_model=BundlePublic)
def rollback(area: str, body: RollbackRequest, request: Request, session: SessionDep,
             principal: PrincipalDep) -> BundlePublic:
    """Make an earlier bundle stable again (admin); by default the one stable before the current one."""
    principal.require("admin")
    row_area = visible_area(session, principal, area)
    current = repo.stable_bundle(session, row_area.id)
    if body.bundle_id is not None:
        found = scoped.bundle(session, principal.scope, body.bundle_id, row_area.id)
        if found is None:
            raise not_found("bundle", body.bundle_id)
        target = found[0]
    else:
        target = _previous_stable(session, principal, row_area.id, current)
        if target is None:
            raise ApiError(409, "nothing_to_roll_back_to", f"area {area} has no earlier stable bundle")
    _require_installable(target)
    repo.record_channel_event(session, row_area.id, target.id, "stable", "rolled_back", body.reason, principal.key_id)
    session.commit()
    enqueue_tracking(row_area.id)
    return _public(request, target, row_area.name, session=session)


def _previous_stable(session, principal: Principal, area_id: str,  # noqa: ANN001
                     current: Bundle | None) -> Bundle | None:
    """The bundle stable before the current one, skipping every bundle a rollback already left: rolling
    back twice goes further back, never forward to the bundle just rolled away from."""
    stable_events = [e for e in repo.channel_history(session, area_id) if e.channel == "stable"]
    left, before = set(), None
    for e in stable_events:
        if e.action == "rolled_back" and before is not None:
            left.add(before)
        before = e.bundle_id
    for e in reversed(stable_events):
        if (current is None or e.bundle_id != current.id) and e.bundle_id not in left:
            found = scoped.bundle(session, principal.scope, e.bundle_id, area_id)
            return None if found is None else found[0]
    return None


def _require_installable(bundle: Bundle) -> None:
    """Vehicles refuse unsigned and expired bundles: making one stable would strand them."""
    if not get_blob_store().exists(artifact_keys.bundle_signature(bundle.archive_key)):
        raise ApiError(409, "not_installable", f"bundle v{bundle.version} is not signed (made before signing existed)")
    expires = bundle.manifest.get("expires")
    if expires is None or datetime.fromisoformat(expires) <= datetime.now(UTC):
        raise ApiError(409, "not_installable", f"bundle v{bundle.version} has expired ({expires})")


@keys_router.get("", response_model=list[SigningKeyPublic])
def signing_keys(principal: PrincipalDep) -> list[SigningKeyPublic]:
    """The public keys bundles are signed with, to provision vehicles (`fleetcast pull --pubkey`)."""
    key = signing_key()
    return [SigningKeyPublic(key_id=key.key_id, algorithm=ALGORITHM, public_key_pem=key.trusted.pem())]


@keys_router.get("/rotations")
def signing_key_rotations(principal: PrincipalDep) -> list[dict]:
    """Rotation records, oldest first: each introduces a new key and is signed by the one before it."""
    return rotation_records()


@router.get("/{bundle_id}/archive", name="bundle_archive", response_class=StreamingResponse,
            responses={200: {"content": {"application/x-tar": {}}}})
def bundle_archive(bundle_id: str, session: SessionDep, principal: PrincipalDep) -> StreamingResponse:
    bundle, area_name = _visible_bundle(session, principal, bundle_id)
    return _stream(bundle, area_name)


@area_router.get("/by-sha256/{sha256}", response_class=StreamingResponse,
                 responses={200: {"content": {"application/x-tar": {}}}})
def bundle_archive_by_hash(area: str, sha256: str, session: SessionDep, principal: PrincipalDep) -> StreamingResponse:
    """The archive whose sha256 the signed latest document names: content-addressed, so any cache or
    mirror can serve it and the vehicle checks what it got."""
    row_area = visible_area(session, principal, area)
    bundle = repo.bundle_by_sha256(session, row_area.id, sha256.lower())
    if bundle is None:
        raise not_found("bundle archive", sha256)
    return _stream(bundle, row_area.name)


def _stream(bundle: Bundle, area_name: str) -> StreamingResponse:
    body = get_blob_store().open_read(bundle.archive_key)

    def chunks():  # noqa: ANN202
        with body:
            while block := body.read(1024 * 1024):
                yield block

    filename = f"{area_name}-v{bundle.version}.tar"
    return StreamingResponse(chunks(), media_type="application/x-tar", headers={
        "ETag": _etag(bundle), "Content-Length": str(bundle.size_bytes),
        "Content-Disposition": f'attachment; filename="{filename}"'})


@router.get("/{bundle_id}/report", name="bundle_report")
def bundle_report(bundle_id: str, session: SessionDep, principal: PrincipalDep) -> Response:
    """The bundle's metric report (ADE/FDE per model and horizon, the split, tuning, config)."""
    bundle, _ = _visible_bundle(session, principal, bundle_id)
    report = json.loads(get_blob_store().get_bytes(bundle.report_key))
    _mark_deleted_logs(session, report)
    return Response(json.dumps(report, indent=2), media_type="application/json")


def _mark_deleted_logs(session, report: dict) -> None:  # noqa: ANN001 - a Session
    """The stored report is immutable; what is read back says which of its logs were deleted since."""
    split = report.get("split") or {}
    entries = [e for k in ("train_logs", "eval_logs") for e in split.get(k) or [] if isinstance(e, dict)]
    gone = scoped.deleted_of(session, [e["id"] for e in entries if "id" in e]) if entries else set()
    for e in entries:
        e["deleted"] = e.get("id") in gone
    split["deleted_logs"] = sorted(gone)
