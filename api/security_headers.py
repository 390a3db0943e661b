"""Security headers on every response. The API serves JSON and archives, never pages to render, so
its Content-Security-Policy allows nothing; the interactive docs (/docs, /redoc) load Swagger UI and
ReDoc from their CDN and keep the browser's default instead. CORS stays off: no
Access-Control-Allow-Origin is ever sent, so browsers on other origins cannot read responses."""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

HEADERS = {
    b"x-content-type-options": b"nosniff",
    b"x-frame-options": b"DENY",
    b"referrer-policy": b"no-referrer",
    b"cross-origin-opener-policy": b"same-origin",
    b"strict-transport-security": b"max-age=31536000",  # ignored by browsers over plain HTTP
}
STRICT_CSP = b"default-src 'none'; frame-ancestors 'none'"
# Exactly FastAPI's documentation pages: a prefix would exempt any path that starts alike (/docsx, /redoc/..).
DOC_PATHS = frozenset({"/docs", "/docs/oauth2-redirect", "/redoc"})


class SecurityHeaders:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        docs = scope.get("path", "") in DOC_PATHS

        async def add(message: Message) -> None:
            if message["type"] == "http.response.start":
                present = {k.lower() for k, _ in message.get("headers", [])}
                extra = [(k, v) for k, v in HEADERS.items() if k not in present]
                if not docs and b"content-security-policy" not in present:
                    extra.append((b"content-security-policy", STRICT_CSP))
                message = {**message, "headers": [*message.get("headers", []), *extra]}
            await send(message)

        await self.app(scope, receive, add)
