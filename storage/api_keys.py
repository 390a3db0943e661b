"""API keys: random tokens shown once, stored as sha256 hashes, looked up by a public prefix and
compared in constant time."""

from __future__ import annotations

import hashlib
import hmac
import secrets
from datetime import UTC, datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from core.errors import FleetcastError
from storage.models import ApiKey

ROLES = ("admin", "uploader", "vehicle")
KEY_PREFIX = "fck"


class KeyError_(FleetcastError):
    kind = "key_error"


def _hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def create_key(session: Session, role: str, areas: list[str], name: str = "") -> tuple[ApiKey, str]:
    """Create a key; returns the row and the token, which is never stored and cannot be recovered."""
    if role not in ROLES:
        raise KeyError_(f"unknown role {role!r}; roles are {', '.join(ROLES)}", role=role)
    if not areas:
        raise KeyError_("a key needs at least one area, or '*' for all")
    prefix = secrets.token_hex(6)
    token = f"{KEY_PREFIX}_{prefix}_{secrets.token_urlsafe(32)}"
    row = ApiKey(prefix=prefix, key_hash=_hash(token), role=role, areas=sorted(set(areas)), name=name)
    session.add(row)
    session.flush()
    return row, token


def authenticate(session: Session, token: str) -> ApiKey | None:
    parts = token.split("_", 2)
    if len(parts) != 3 or parts[0] != KEY_PREFIX:
        return None
    row = session.scalar(select(ApiKey).where(ApiKey.prefix == parts[1]))
    if row is None or row.revoked_at is not None:
        return None
    return row if hmac.compare_digest(row.key_hash, _hash(token)) else None


def revoke_key(session: Session, key_id_or_prefix: str) -> ApiKey:
    row = session.scalar(
        select(ApiKey).where((ApiKey.id == key_id_or_prefix) | (ApiKey.prefix == key_id_or_prefix))
    )
    if row is None:
        raise KeyError_("no such key", key=key_id_or_prefix)
    row.revoked_at = datetime.now(UTC)
    return row


def list_keys(session: Session) -> list[ApiKey]:
    return list(session.scalars(select(ApiKey).order_by(ApiKey.created_at)))
