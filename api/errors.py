"""HTTP errors: every error answers with a JSON body a person can act on."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from core.errors import ConfigError, FleetcastError, LogRejected, MapImportError
from storage.blobs import BlobNotFound, StorageError

log = logging.getLogger("fleetcast.api")


class ApiError(Exception):
    def __init__(self, status: int, error: str, message: str, headers: dict[str, str] | None = None,
                 **where: Any) -> None:
        self.status, self.error, self.message, self.where = status, error, message, where
        self.headers = headers
        super().__init__(message)


def not_found(what: str, ident: str) -> ApiError:
    return ApiError(404, "not_found", f"{what} {ident!r} not found (or not visible to this key)")


# Order matters: the first matching class wins. Lost data is a server fault (500), not worth a retry;
# other storage errors are usually transient (503).
_DOMAIN_STATUS = {ConfigError: 422, MapImportError: 422, LogRejected: 422, BlobNotFound: 500, StorageError: 503}


def _body(error: str, message: str, where: dict[str, Any] | None = None) -> dict[str, Any]:
    return {"error": error, "message": message, "where": where or {}}


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(_req: Request, exc: ApiError) -> JSONResponse:
        headers = {"WWW-Authenticate": "Bearer"} if exc.status == 401 else {}
        headers.update(exc.headers or {})
        return JSONResponse(_body(exc.error, exc.message, exc.where), status_code=exc.status, headers=headers)

    @app.exception_handler(FleetcastError)
    async def _domain_error(_req: Request, exc: FleetcastError) -> JSONResponse:
        status = next((code for cls, code in _DOMAIN_STATUS.items() if isinstance(exc, cls)), 400)
        return JSONResponse(exc.to_dict(), status_code=status)

    @app.exception_handler(RequestValidationError)
    async def _validation(_req: Request, exc: RequestValidationError) -> JSONResponse:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e.get('loc', []))}: {e.get('msg')}" for e in exc.errors()
        )
        return JSONResponse(_body("invalid_request", f"request is invalid: {problems}"), status_code=422)

    @app.exception_handler(Exception)
    async def _unexpected(req: Request, exc: Exception) -> JSONResponse:
        # Still a JSON body a person can act on; the traceback goes to the server log.
        log.exception("unhandled error on %s %s", req.method, req.url.path)
        return JSONResponse(_body("internal_error", f"internal error ({type(exc).__name__}); the server log "
                                  "has the details"), status_code=500)

    @app.exception_handler(StarletteHTTPException)
    async def _http(_req: Request, exc: StarletteHTTPException) -> JSONResponse:
        error = "too_large" if exc.status_code == 413 else "http_error"
        return JSONResponse(_body(error, str(exc.detail)), status_code=exc.status_code)
