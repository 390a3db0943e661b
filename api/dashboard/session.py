"""Dashboard sessions: after a login with an API key, the browser keeps a cookie holding a signed,
expiring token that names the key's id, never the key itself. Every request re-reads the key row, so a
revoked key loses the dashboard at once; the token only says which key logged in and when.

The signing secret is the `dashboard_secret` setting, or one generated on first use into the home
directory, race-free like the bundle signing key (storage/signing_keys.py): the API processes may all start
first, so it is written to a temporary file and published with a hard link, and a loser reads the
winner's secret. Readable by its owner only.
"""

from __future__ import annotations

import secrets
from functools import lru_cache
from pathlib import Path

from itsdangerous import BadSignature, URLSafeTimedSerializer

from storage.settings import Settings
from storage.temp_files import create_secret_once

COOKIE = "fleetcast_dashboard"
_SALT = "fleetcast-dashboard-session"


def issue(settings: Settings, key_id: str) -> str:
    return _serializer(_secret(settings)).dumps({"key": key_id})


def key_id(settings: Settings, token: str) -> str | None:
    """The key id a token names, or None when it is forged, malformed or older than the session lifetime."""
    try:
        doc = _serializer(_secret(settings)).loads(token, max_age=max_age_s(settings))
    except BadSignature:  # SignatureExpired is a BadSignature too
        return None
    value = doc.get("key") if isinstance(doc, dict) else None
    return value if isinstance(value, str) else None


def max_age_s(settings: Settings) -> int:
    return max(60, int(settings.dashboard_session_hours * 3600))


@lru_cache(maxsize=4)
def _serializer(secret: str) -> URLSafeTimedSerializer:
    return URLSafeTimedSerializer(secret, salt=_SALT)


def _secret(settings: Settings) -> str:
    if settings.dashboard_secret is not None:
        return settings.dashboard_secret.get_secret_value()
    return _from_file(Path(settings.home_dir).resolve() / "dashboard-secret")


@lru_cache(maxsize=4)
def _from_file(path: Path) -> str:
    return create_secret_once(path, lambda: secrets.token_urlsafe(48).encode()).decode().strip()
