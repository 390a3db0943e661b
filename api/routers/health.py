"""Liveness (`/healthz`, the process) and readiness (`/readyz`: database, broker, storage)."""

from __future__ import annotations

import logging

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from sqlalchemy import text

from api.deps import Credentials, CredentialsDep, SettingsDep, authenticate_request
from api.schemas import Health
from storage.blobs import get_blob_store
from storage.db import get_engine, session_scope
from storage.settings import Settings

log = logging.getLogger(__name__)

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health)
def healthz() -> Health:
    return Health(status="ok")


def _check_database() -> None:
    with get_engine().connect() as conn:
        conn.execute(text("SELECT 1"))


def _check_broker() -> None:
    from workers.celery_app import celery_app

    with celery_app.connection_for_write() as conn:
        conn.ensure_connection(max_retries=1, timeout=3)


def _is_admin(credentials: Credentials, settings: Settings) -> bool:
    try:
        with session_scope() as session:
            return authenticate_request(session, settings, credentials).role == "admin"
    except Exception:  # noqa: BLE001 - no database, no key, a wrong key: the caller is no admin
        return False


@router.get("/readyz", response_model=Health, responses={503: {"model": Health}})
async def readyz(credentials: CredentialsDep, settings: SettingsDep) -> JSONResponse:
    """Which component is down. Its error text (endpoints, bucket names, hosts) goes to the server log
    and to an admin key only: anyone may probe readiness."""
    checks: dict[str, str] = {}
    details: dict[str, str] = {}
    for name, check in (("database", _check_database), ("broker", _check_broker),
                        ("storage", lambda: get_blob_store().ping())):
        try:
            await run_in_threadpool(check)
            checks[name] = "ok"
        except Exception as e:  # readiness reports every failure by name instead of raising
            checks[name] = "unreachable"
            details[name] = f"unreachable: {type(e).__name__}: {e}"
            log.warning("readiness: %s %s", name, details[name])
    if details and credentials.token and await run_in_threadpool(_is_admin, credentials, settings):
        checks.update(details)
    ok = all(v == "ok" for v in checks.values())
    return JSONResponse(Health(status="ok" if ok else "unavailable", checks=checks).model_dump(),
                        status_code=200 if ok else 503)
