"""The box's HTTP app: the phone viewer, the read-only shot API and the admin API.

Built by ``create_app(store, status, config, controller=None, bus=None)``; the services live
on ``app.state`` (``store``, ``status``, ``config``, ``controller``, ``bus``, ``events``,
``file_cache``, ``request_counter``, ``stopping``). Routes and their rules: docs/http-api.md.

No CORS (no cross-origin headers are ever sent); the interactive docs at ``/docs`` are Swagger UI
served by the box (``make viewer`` copies it from npm into static/vendor/swagger-ui);
JSON errors without stack traces, request bodies capped at ``config.http.max_body_bytes``, no
Range requests and only the box's own host names (``appliance.http.guard``).
"""
import asyncio
import contextlib
import logging
import mimetypes
import threading
import time
from pathlib import Path
from typing import Any, AsyncIterator, Optional

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, RedirectResponse, Response
from starlette.staticfiles import StaticFiles

from appliance.http import admin as admin_routes
from appliance.http import api as api_routes
from appliance.http import exports as export_routes
from appliance.http import health as health_routes
from appliance.http.errors import install_error_handlers
from appliance.http.events import EventStreams
from appliance.http.files import FileCache
from appliance.http.guard import HostAllowList, StripRange, box_names
from appliance.http.health import ShotMetrics
from appliance.http.middleware import (
    BodyLimitMiddleware,
    GzipExceptEvents,
    RequestCounter,
    ResponseCounts,
    SecurityHeaders,
)
from appliance.http.openapi import install_openapi
from appliance.state import Controller, EventBus

log = logging.getLogger(__name__)
mimetypes.add_type("application/manifest+json", ".webmanifest")  # Python 3.8's table lacks it

STATIC_DIR = Path(__file__).resolve().parents[1] / "static"
VENDOR_X_ITE = STATIC_DIR / "vendor" / "x_ite"
PAGE = STATIC_DIR / "index.html"
GONE_PAGE = STATIC_DIR / "gone.html"
DOCS_PAGE = STATIC_DIR / "docs.html"
VENDOR_SWAGGER = STATIC_DIR / "vendor" / "swagger-ui"


class CachedStaticFiles(StaticFiles):
    """StaticFiles (ETag, If-None-Match -> 304) plus Cache-Control: a week for the vendored X3D
    browser, revalidate-every-time for the viewer's own files (they change with an update)."""

    def file_response(self, full_path: Any, stat_result: Any, scope: Any, status_code: int = 200) -> Response:
        response = super().file_response(full_path, stat_result, scope, status_code)
        vendored = "/vendor/" in str(full_path).replace("\\", "/")
        response.headers["Cache-Control"] = "public, max-age=604800" if vendored else "no-cache"
        return response


def _page_response() -> Response:
    return FileResponse(str(PAGE), media_type="text/html", headers={"Cache-Control": "no-cache"})


def create_app(store: Any, status: Any, config: Any, controller: Optional[Any] = None, bus: Optional[EventBus] = None,
               *, sse_keepalive_s: float = 15.0) -> FastAPI:
    """The FastAPI app over a ShotStore, a Status and a MoltConfig.

    controller: the daemon's Controller (default: the base Controller acting on store/status).
    bus: the EventBus the pipeline publishes on (default: the status's bus, else a new one);
    when the store has no ``on_saved`` listener, each save is published as a ``shot`` event.
    sse_keepalive_s: seconds between keep-alive comments on an idle event stream.
    """
    if not (0.05 <= float(sse_keepalive_s) <= 300.0):
        raise ValueError(f"create_app: sse_keepalive_s must be in 0.05..300 s (got {sse_keepalive_s!r})")
    if bus is None:
        bus = getattr(status, "_bus", None) or EventBus()
    if getattr(store, "on_saved", "absent") is None:
        store.on_saved = lambda meta: bus.publish("shot", meta)
    shot_metrics = ShotMetrics()
    if hasattr(store, "on_saved"):
        shot_metrics.attach(store)
    stopping = threading.Event()

    async def heartbeat() -> None:
        # The daemon feeds the systemd watchdog only while this loop ticks (ServerThread.answering).
        while True:
            app.state.heartbeat_monotonic = time.monotonic()
            await asyncio.sleep(1.0)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        stopping.clear()
        beat = asyncio.ensure_future(heartbeat())
        try:
            yield
        finally:
            stopping.set()
            beat.cancel()

    from molt_core import __version__
    app = FastAPI(title="molt", version=__version__, docs_url=None, redoc_url=None,
                  openapi_url="/api/openapi.json", lifespan=lifespan)
    app.state.store = store
    app.state.status = status
    app.state.config = config
    app.state.controller = controller if controller is not None else Controller(store, status)
    app.state.bus = bus
    app.state.stopping = stopping
    app.state.heartbeat_monotonic = None
    app.state.events = EventStreams(bus, sse_keepalive_s, stopping,
                                    per_client=config.http.max_event_streams_per_client, store=store)
    app.state.file_cache = FileCache()
    app.state.path_cache = {}   # (shot id, file name) -> (store version, path): see api.shot_file
    app.state.latest_cache = None
    app.state.request_counter = ResponseCounts()
    app.state.shot_metrics = shot_metrics
    install_error_handlers(app)
    install_openapi(app)

    @app.api_route("/", methods=["GET", "HEAD"], include_in_schema=False)
    def index() -> Response:
        return _page_response()

    @app.get("/docs", include_in_schema=False)
    def docs() -> Response:
        if not (VENDOR_SWAGGER / "swagger-ui-bundle.js").is_file():
            return Response("<!DOCTYPE html><title>molt: API docs missing</title><h1>The API docs are not installed</h1>"
                            "<p>Swagger UI comes with the viewer: run <code>make viewer</code> (or install a release "
                            "tarball). The API itself is described at <a href=\"/api/openapi.json\">/api/openapi.json"
                            "</a>.</p>", status_code=503, media_type="text/html")
        return FileResponse(str(DOCS_PAGE), media_type="text/html", headers={"Cache-Control": "no-cache"})

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> Response:
        return RedirectResponse("/static/favicon.svg", status_code=301)

    @app.get("/shots/latest.x3d", include_in_schema=False)
    def latest_x3d(request: Request) -> Response:
        return api_routes.latest_x3d(request)

    @app.api_route("/shots/{shot_id}", methods=["GET", "HEAD"], include_in_schema=False)
    def shot_page(request: Request, shot_id: str) -> Response:
        from appliance.store import valid_shot_id
        try:
            if not valid_shot_id(shot_id):
                raise KeyError(shot_id)
            request.app.state.store.get(shot_id)
        except KeyError:  # a person followed a link: a page that says so, not JSON
            return FileResponse(str(GONE_PAGE), status_code=404, media_type="text/html",
                                headers={"Cache-Control": "no-cache"})
        return _page_response()

    app.include_router(health_routes.router)
    app.include_router(export_routes.router)  # before api's /api/shots/{id}/{name}
    app.include_router(api_routes.router)
    app.include_router(admin_routes.router)
    # follow_symlink: a development checkout links vendor/ to the npm build (an install copies it);
    # Starlette 0.41 answers 404 for a symlinked folder without it. ".." is refused either way.
    app.mount("/static", CachedStaticFiles(directory=str(STATIC_DIR), check_dir=False, follow_symlink=True),
              name="static")
    if not (VENDOR_X_ITE / "x_ite.min.js").is_file():
        log.warning("the viewer's X3D browser is missing from %s (run `make viewer`)", VENDOR_X_ITE)

    # Outermost last: Range is gone before anything, counting sees every response (a refused
    # host too), the body limit runs before any route.
    app.add_middleware(GzipExceptEvents, minimum_size=1000)
    app.add_middleware(BodyLimitMiddleware, max_bytes=config.http.max_body_bytes)
    app.add_middleware(SecurityHeaders)
    allowed = config.http.allowed_hosts
    app.add_middleware(HostAllowList, names=None if "*" in allowed else box_names(allowed))
    app.add_middleware(RequestCounter, counts=app.state.request_counter)
    app.add_middleware(StripRange)
    return app


__all__ = ["create_app", "STATIC_DIR"]
