"""JSON errors for every failure, never a stack trace: ``{"error": "<what went wrong>"}``."""
import logging
from typing import Dict, Optional

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from appliance.store import StoreError, StoreFullError, valid_shot_id

log = logging.getLogger(__name__)


class ApiError(Exception):
    """An error response: status code, message, optional headers."""

    def __init__(self, status_code: int, message: str, headers: Optional[Dict[str, str]] = None) -> None:
        super().__init__(message)
        self.status_code = status_code
        self.message = message
        self.headers = headers


def check_shot_id(shot_id: str) -> None:
    """400 unless ``shot_id`` has the store's id form (which rules out any path)."""
    if not valid_shot_id(shot_id):
        shown = shot_id if len(shot_id) <= 64 else shot_id[:64] + "..."
        raise ApiError(400, f"invalid shot id {shown!r}: expected YYYYmmdd-HHMMSS-fff[-N]")


def _json(status: int, message: str, headers: Optional[Dict[str, str]] = None) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status, headers=headers)


def _validation_message(exc: RequestValidationError) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err.get("loc", ()))
        parts.append(f"{loc}: {err.get('msg')}")
    return "invalid request: " + "; ".join(parts)


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError) -> JSONResponse:
        return _json(exc.status_code, exc.message, exc.headers)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        message = exc.detail if isinstance(exc.detail, str) else "error"
        if exc.status_code == 404 and message == "Not Found":
            message = f"no such page: {request.url.path}"
        elif exc.status_code == 405:
            message = f"method {request.method} not allowed on {request.url.path}"
        return _json(exc.status_code, message, getattr(exc, "headers", None))

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        return _json(422, _validation_message(exc))

    @app.exception_handler(StoreFullError)
    async def _full(request: Request, exc: StoreFullError) -> JSONResponse:
        return _json(507, str(exc))

    @app.exception_handler(StoreError)
    async def _store(request: Request, exc: StoreError) -> JSONResponse:
        log.error("store error on %s %s: %s", request.method, request.url.path, exc)
        return _json(500, "the shot store failed; see the box's log")

    @app.exception_handler(Exception)
    async def _crash(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return _json(500, "internal server error; see the box's log")


__all__ = ["ApiError", "check_shot_id", "install_error_handlers"]
