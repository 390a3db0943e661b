"""Dependencies: the database session (the request owns the transaction), the caller's key, and area
scoping. Out-of-scope areas answer exactly like missing ones, so a key never learns what else exists."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Header, Request
from sqlalchemy.orm import Session

from api.auth_limits import auth_limiter
from api.errors import ApiError, not_found
from storage import scoped
from storage.api_keys import authenticate
from storage.db import session_scope
from storage.models import Area
from storage.scoped import AreaScope
from storage.settings import Settings, get_settings


def get_session() -> Iterator[Session]:
    with session_scope() as session:
        yield session


# Function scope: the transaction commits when the handler returns, before the response is sent (so a
# 201 means committed), and no connection is held while a response streams.
SessionDep = Annotated[Session, Depends(get_session, scope="function")]
async def current_settings() -> Settings:
    # async: a plain function dependency would cost every request a threadpool hop for a cached object.
    return get_settings()


SettingsDep = Annotated[Settings, Depends(current_settings)]


@dataclass(frozen=True, slots=True)
class Principal:
    key_id: str
    role: str
    areas: tuple[str, ...]

    @property
    def scope(self) -> AreaScope:
        """What the key may read: every read of an area-owned row goes through storage/scoped.py with it."""
        return AreaScope(self.areas)

    def require(self, *roles: str) -> None:
        if self.role not in roles:
            raise ApiError(403, "forbidden", f"a {self.role} key cannot do this; it needs role {' or '.join(roles)}")


@dataclass(frozen=True, slots=True)
class Credentials:
    """What a request presents: its key (or None) and the client address the failed-auth limiter counts."""
    token: str | None
    address: str


async def get_credentials(
    request: Request,
    authorization: Annotated[str | None, Header()] = None,
    x_api_key: Annotated[str | None, Header()] = None,
) -> Credentials:
    # async: reading headers needs no thread, and hot paths authenticate inside their own one hop.
    return Credentials(presented_key(authorization, x_api_key), request.client.host if request.client else "unknown")


def presented_key(authorization: str | None, x_api_key: str | None) -> str | None:
    """The key a request presents: `Authorization: Bearer <key>`, else `X-Api-Key`."""
    token = x_api_key
    if authorization and authorization.lower().startswith("bearer "):
        token = authorization[7:].strip()
    return token or None


CredentialsDep = Annotated[Credentials, Depends(get_credentials)]


def authenticate_request(session: Session, settings: Settings, credentials: Credentials) -> Principal:
    if not credentials.token:
        raise ApiError(401, "unauthorized", "missing API key: send 'Authorization: Bearer <key>'")
    address = credentials.address
    limiter = auth_limiter(settings)
    wait = limiter.retry_after(address, settings.auth_failures_per_minute)
    if wait is not None:
        raise ApiError(429, "too_many_failed_logins", f"too many invalid API keys from {address}; retry in {wait} s",
                       headers={"Retry-After": str(wait)})
    row = authenticate(session, credentials.token)
    if row is None:
        limiter.failed(address)
        raise ApiError(401, "unauthorized", "invalid or revoked API key")
    return Principal(row.id, row.role, tuple(row.areas))


def get_principal(session: SessionDep, settings: SettingsDep, credentials: CredentialsDep) -> Principal:
    return authenticate_request(session, settings, credentials)


PrincipalDep = Annotated[Principal, Depends(get_principal)]


def visible_area(session: Session, principal: Principal, name: str) -> Area:
    area = scoped.area(session, principal.scope, name)
    if area is None:
        raise not_found("area", name)
    return area
