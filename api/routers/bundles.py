"""Bundles: what vehicles pull. `latest` carries an ETag and answers If-None-Match with 304."""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta
from typing import Annotated

from fastapi import APIRouter, Header, Request, Response
from fastapi.responses import StreamingResponse

from api.deps import Principal, PrincipalDep, SessionDep, SettingsDep, visible_area
from api.errors import not_found
from api.schemas import BundlePublic, SigningKeyPublic
from core.bundles.signing import ALGORITHM
from core.bundles.verify import signed_latest
from storage import repositories as repo
from storage.blobs import get_blob_store
from storage.models import Bundle
from storage.signing import signature_blob_key, signing_key

area_router = APIRouter(prefix="/v1/areas/{area}/bundles", tags=["bundles"])
router = APIRouter(prefix="/v1/bundles", tags=["bundles"])
keys_router = APIRouter(prefix="/v1/signing-keys", tags=["bundles"])


def _public(request: Request, bundle: Bundle, area_name: str, latest: dict | None = None) -> BundlePublic:
    blobs = get_blob_store()
    sig_key = signature_blob_key(bundle.archive_key)
    signature = json.loads(blobs.get_bytes(sig_key)) if blobs.exists(sig_key) else None
    return BundlePublic(
        id=bundle.id, area=area_name, version=bundle.version, job_id=bundle.job_id, sha256=bundle.sha256,
        size_bytes=bundle.size_bytes, created_at=bundle.created_at, manifest=bundle.manifest,
        archive_url=str(request.url_for("bundle_archive", bundle_id=bundle.id)),
        report_url=str(request.url_for("bundle_report", bundle_id=bundle.id)),
        manifest_signature=signature, latest=latest,
    )


def _etag(bundle: Bundle) -> str:
    return f'"{bundle.sha256}"'


def _matches(if_none_match: str, etag: str) -> bool:
    """RFC 9110 weak comparison: `W/` prefixes (which proxies add) are ignored and `*` matches any."""
    tags = [t.strip() for t in if_none_match.split(",")]
    return "*" in tags or etag in [t[2:] if t.startswith("W/") else t for t in tags]


@area_router.get("", response_model=list[BundlePublic])
def list_bundles(area: str, request: Request, session: SessionDep, principal: PrincipalDep) -> list[BundlePublic]:
    row_area = visible_area(session, principal, area)
    return [_public(request, b, row_area.name) for b in repo.list_bundles(session, row_area.id)]


@area_router.get("/latest", response_model=BundlePublic,
                 responses={304: {"description": "The caller's bundle (If-None-Match) is still the latest"}})
def latest_bundle(
    area: str, request: Request, response: Response, session: SessionDep, principal: PrincipalDep,
    settings: SettingsDep, if_none_match: Annotated[str | None, Header()] = None,
) -> BundlePublic | Response:
    row_area = visible_area(session, principal, area)
    bundle = repo.latest_bundle(session, row_area.id)
    if bundle is None:
        raise not_found("bundle of area", area)
    etag = _etag(bundle)
    if if_none_match and _matches(if_none_match, etag):
        return Response(status_code=304, headers={"ETag": etag})
    response.headers["ETag"] = etag
    # Signed per request and short-lived: a replayed old answer cannot hold a vehicle on an old bundle
    # for longer than latest_lifetime_s (core/bundles/verify.py).
    latest = signed_latest(signing_key(), row_area.name, bundle.version, bundle.sha256, datetime.now(UTC),
                           timedelta(seconds=settings.latest_lifetime_s))
    return _public(request, bundle, row_area.name, latest)


def _visible_bundle(session, principal: Principal, bundle_id: str) -> tuple[Bundle, str]:  # noqa: ANN001
    bundle = repo.bundle_by_id(session, bundle_id)
    area = repo.area_by_id(session, bundle.area_id) if bundle else None
    if bundle is None or area is None or not principal.sees(area.name):
        raise not_found("bundle", bundle_id)
    return bundle, area.name


@keys_router.get("", response_model=list[SigningKeyPublic])
def signing_keys(principal: PrincipalDep) -> list[SigningKeyPublic]:
    """The public keys bundles are signed with, to provision vehicles (`fleetcast pull --pubkey`)."""
    key = signing_key()
    return [SigningKeyPublic(key_id=key.key_id, algorithm=ALGORITHM, public_key_pem=key.trusted.pem())]


@router.get("/{bundle_id}/archive", name="bundle_archive", response_class=StreamingResponse,
            responses={200: {"content": {"application/x-tar": {}}}})
def bundle_archive(bundle_id: str, session: SessionDep, principal: PrincipalDep) -> StreamingResponse:
    bundle, area_name = _visible_bundle(session, principal, bundle_id)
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
    return Response(json.dumps(report, indent=2), media_type="application/json")
