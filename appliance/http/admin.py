"""Admin routes: pin, unpin and delete a shot, switch modality, re-find the baize.

Every route needs ``Authorization: Bearer <http.admin_token>``, compared in constant time
(``hmac.compare_digest``); anything else is 401. With no token configured the admin API is off
(every admin request is 401 saying so). The actions go through the Controller, the same path
as the serial panel.
"""
import hmac
from typing import Any, Dict

from fastapi import APIRouter, Depends, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from appliance.http.errors import ApiError, check_shot_id

BEARER = {"WWW-Authenticate": 'Bearer realm="molt admin"'}


def require_admin(request: Request) -> None:
    token = request.app.state.config.http.admin_token
    if not token:
        raise ApiError(401, "the admin API is off: no http.admin_token is configured", BEARER)
    header = request.headers.get("authorization", "")
    scheme, _, given = header.partition(" ")
    ok = scheme.lower() == "bearer" and hmac.compare_digest(given.strip().encode("utf-8"), token.encode("utf-8"))
    if not ok:
        raise ApiError(401, "admin routes need the header 'Authorization: Bearer <http.admin_token>'", BEARER)


router = APIRouter(prefix="/api/admin", dependencies=[Depends(require_admin)])


class ModalityBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    modality: str = Field(min_length=1, max_length=32)


def _controller_call(request: Request, fn: Any, *args: Any) -> Any:
    try:
        return fn(*args)
    except KeyError as exc:
        shown = exc.args[0] if exc.args else ""
        raise ApiError(404, f"no shot with id {shown!r}" if shown else "not found") from None
    except ValueError as exc:
        raise ApiError(400, str(exc)) from None


def _publish(request: Request, kind: str, data: Dict[str, Any]) -> None:
    bus = request.app.state.bus
    if bus is not None:
        bus.publish(kind, data)


@router.post("/shots/{shot_id}/pin")
def pin(request: Request, shot_id: str) -> JSONResponse:
    check_shot_id(shot_id)
    svc = request.app.state
    _controller_call(request, svc.controller.pin, shot_id, True)
    meta = svc.store.get(shot_id)
    _publish(request, "pinned", {"id": shot_id, "pinned": True})
    return JSONResponse(meta)


@router.post("/shots/{shot_id}/unpin")
def unpin(request: Request, shot_id: str) -> JSONResponse:
    check_shot_id(shot_id)
    svc = request.app.state
    _controller_call(request, svc.controller.pin, shot_id, False)
    meta = svc.store.get(shot_id)
    _publish(request, "pinned", {"id": shot_id, "pinned": False})
    return JSONResponse(meta)


@router.delete("/shots/{shot_id}")
def delete(request: Request, shot_id: str) -> JSONResponse:
    check_shot_id(shot_id)
    _controller_call(request, request.app.state.controller.delete, shot_id)
    _publish(request, "deleted", {"id": shot_id})
    return JSONResponse({"deleted": shot_id})


@router.post("/modality")
def set_modality(request: Request, body: ModalityBody) -> JSONResponse:
    _controller_call(request, request.app.state.controller.set_modality, body.modality)
    return JSONResponse({"modality": body.modality})


@router.post("/refind-baize", status_code=202)
def refind_baize(request: Request) -> JSONResponse:
    _controller_call(request, request.app.state.controller.refind_baize)
    return JSONResponse({"accepted": "the baize will be re-found on the next still frame"}, status_code=202)


__all__ = ["router", "require_admin"]
