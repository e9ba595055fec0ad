"""The OpenAPI document as the API really is: response models on the JSON routes, the one error
body every failure has (``{"error": "..."}``: the 422 FastAPI documents by default is never
sent in that form), and bearer security on the admin routes. Applied to the generated schema
once (``install_openapi(app)``), so the routes keep their plain signatures."""
import warnings
from typing import Any, Dict, List, Optional

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel, ConfigDict, Field


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class ErrorBody(BaseModel):
    error: str = Field(description="what went wrong, naming the value and what is allowed")


class ShotLinks(_Open):
    self: str
    shot_json: str
    x3d: str
    thumbnail: str
    viewer: str
    tracks_csv: str
    trajectory_png: str
    trajectory_svg: str


class ShotMeta(_Open):
    id: str = Field(description="YYYYmmdd-HHMMSS-fff[-N], UTC")
    created_at: str
    modality: Optional[str] = None
    n_balls: int
    n_potted: int
    pinned: bool
    start_frame: Optional[int] = None
    end_frame: Optional[int] = None
    duration_s: Optional[float] = None
    bytes: int
    fps: float
    n_frames: int
    end_reason: Optional[str] = Field(default=None, description="why the shot ended: still, max_duration (cut at "
                                      "the limit), camera_lost, end_of_stream or stopped")
    cut_at_s: Optional[float] = Field(default=None, description="a shot stored cut at the box's limit "
                                      "([shot] max_shot_s): the limit, s")
    summary: Optional[Dict[str, Any]] = None
    links: Optional[ShotLinks] = None


class ShotList(BaseModel):
    shots: List[ShotMeta]
    next_before: Optional[str] = Field(description="the id to pass as ?before= for the next page; null on the last")


class StatusBody(_Open):
    state: Optional[str] = None
    modality: Optional[str] = None
    camera_connected: Optional[bool] = None
    frames_fresh: bool
    last_frame_age_s: Optional[float] = None
    latest_shot_id: Optional[str] = None
    disk: Dict[str, Any]
    admin_enabled: bool


class Health(_Open):
    ok: bool
    error: Optional[str] = None


class AdminDone(_Open):
    pass


MODELS = (ErrorBody, ShotLinks, ShotMeta, ShotList, StatusBody, Health, AdminDone)
# (path, method) -> model of the 200 (or 202) body
BODIES = {
    ("/api/shots", "get"): "ShotList",
    ("/api/shots/latest", "get"): "ShotMeta",
    ("/api/shots/{shot_id}", "get"): "ShotMeta",
    ("/api/status", "get"): "StatusBody",
    ("/healthz", "get"): "Health",
    ("/livez", "get"): "Health",
    ("/readyz", "get"): "Health",
}
ERRORS = {"400": "bad input (named in the message)", "401": "no or wrong admin token",
          "404": "no such shot or file", "413": "request body too large", "422": "invalid request (named)",
          "500": "the box failed; see its log", "503": "not available now (the reason is given)",
          "507": "the disk is full: nothing was stored"}


def _ref(name: str) -> Dict[str, str]:
    return {"$ref": f"#/components/schemas/{name}"}


def build_openapi(app: FastAPI) -> Dict[str, Any]:
    with warnings.catch_warnings():
        # a GET-and-HEAD route gets one operationId for both; made unique below
        warnings.filterwarnings("ignore", message="Duplicate Operation ID")
        doc = get_openapi(title=app.title, version=app.version, routes=app.routes,
                          description="The molt box's API: shots, their files and exports, status, health, metrics, "
                                      "and the admin routes (bearer token). Every error is `{\"error\": \"...\"}`.")
    seen = set()
    for ops in doc.get("paths", {}).values():
        for method, op in ops.items():
            oid = op.get("operationId")
            if oid in seen:
                op["operationId"] = f"{oid}_{method}"
            seen.add(op.get("operationId"))
    schemas = doc.setdefault("components", {}).setdefault("schemas", {})
    for m in MODELS:
        s = m.model_json_schema(ref_template="#/components/schemas/{model}")
        for name, sub in s.pop("$defs", {}).items():
            schemas.setdefault(name, sub)
        schemas[m.__name__] = s
    for name in ("HTTPValidationError", "ValidationError"):
        schemas.pop(name, None)
    doc["components"]["securitySchemes"] = {"admin_token": {
        "type": "http", "scheme": "bearer", "description": "the box's http.admin_token"}}
    for path, ops in doc.get("paths", {}).items():
        for method, op in ops.items():
            responses = op.setdefault("responses", {})
            model = BODIES.get((path, method))
            if model is not None:
                ok = responses.setdefault("200", {"description": "OK"})
                ok["content"] = {"application/json": {"schema": _ref(model)}}
            elif path.startswith("/api/admin/"):
                code = "202" if "202" in responses else "200"
                responses[code] = {"description": responses.get(code, {}).get("description", "done"),
                                   "content": {"application/json": {"schema": _ref("AdminDone")}}}
            codes = {"422"} if "422" in responses else set()
            if "{shot_id}" in path:
                codes |= {"400", "404"}
            if path.startswith("/api/admin/"):
                codes |= {"401"}
                op["security"] = [{"admin_token": []}]
            if path in ("/healthz", "/readyz"):
                codes |= {"503"}
            for code in sorted(codes):
                responses[code] = {"description": ERRORS[code],
                                   "content": {"application/json": {"schema": _ref("ErrorBody")}}}
    return doc


def install_openapi(app: FastAPI) -> None:
    """Serve ``build_openapi(app)`` (built once, on first request) as the app's OpenAPI."""

    def openapi() -> Dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = build_openapi(app)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


__all__ = ["install_openapi", "build_openapi", "ErrorBody", "MODELS"]
