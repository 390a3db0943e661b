"""Request bodies are bounded, and a key is required, before any body is read.

Every request body that is not a file upload (a drive log or a map, which stream under their own
limits) is capped at `Settings.max_body_bytes`: a declared Content-Length above it is refused at once,
and a chunked body is counted as it arrives and refused when it passes the cap. Either way the answer
is 413 and nothing has been parsed. A `/v1/` request with a body must also carry a valid key before
its body is read: a stranger cannot make the API parse megabytes to learn that it needs a key.
"""

from __future__ import annotations

import json
import re

from starlette.concurrency import run_in_threadpool
from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.deps import Credentials, authenticate_request, presented_key
from api.errors import ApiError
from storage.db import session_scope
from storage.settings import get_settings

# The file uploads: they stream to disk or memory under their own caps (docs/api.md); a tus PATCH is
# one part of a resumable upload (Settings.upload_part_max_bytes).
UPLOADS = (("POST", re.compile(r"^/v1/areas/[^/]+/logs/?$")), ("PUT", re.compile(r"^/v1/areas/[^/]+/map/?$")),
           ("PATCH", re.compile(r"^/v1/areas/[^/]+/uploads/[^/]+/?$")))
WITH_BODY = frozenset({"POST", "PUT", "PATCH", "DELETE"})


def _is_upload(method: str, path: str) -> bool:
    return any(method == m and rx.match(path) for m, rx in UPLOADS)


async def _answer(send: Send, status: int, error: str, message: str, extra: list | None = None) -> None:
    body = json.dumps({"error": error, "message": message}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                            *(extra or [])]})
    await send({"type": "http.response.body", "body": body})


def _check_key(scope: Scope) -> None:
    """Raises the 401 / 429 the route's own dependency would (api/deps.py), before the body is read."""
    headers = Headers(scope=scope)
    token = presented_key(headers.get("authorization"), headers.get("x-api-key"))
    client = scope.get("client")
    with session_scope() as session:
        authenticate_request(session, get_settings(), Credentials(token, client[0] if client else "unknown"))


class BodyLimit:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        method, path = scope.get("method", ""), scope.get("path", "")
        if scope["type"] != "http" or method not in WITH_BODY or _is_upload(method, path):
            await self.app(scope, receive, send)
            return
        limit = get_settings().max_body_bytes
        declared = Headers(scope=scope).get("content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await _answer(send, 413, "too_large", f"request body of {declared} bytes exceeds the maximum of {limit} "
                                                  "bytes")
            return
        if path.startswith("/v1/"):
            try:
                await run_in_threadpool(_check_key, scope)
            except ApiError as e:
                extra = [(b"www-authenticate", b"Bearer")] if e.status == 401 else []
                extra += [(k.lower().encode(), v.encode()) for k, v in (e.headers or {}).items()]
                await _answer(send, e.status, e.error, e.message, extra)
                return
        received = 0

        async def counted() -> Message:
            # A chunked body has no declared length: counted as it arrives. The route's body reader
            # passes HTTPException through, so the client gets this 413 (api/errors.py renders it).
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise HTTPException(413, f"request body exceeds the maximum of {limit} bytes")
            return message

        await self.app(scope, counted, send)
