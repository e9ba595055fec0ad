"""The read-only routes: shots, stored files, status, events, health and metrics.

Open to anyone on the club network. Handlers that touch the store are plain ``def`` (or hand
their store work to a worker thread) so they never stall the event loop behind a save; the two
routes phones poll (the newest shot, its files) answer from memory while the store is unchanged.
"""
import hashlib
import json
import time
from typing import Any, Dict, Optional, Tuple

import anyio
from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse, PlainTextResponse, RedirectResponse, Response, StreamingResponse

from appliance.http.errors import ApiError, check_shot_id
from appliance.http.files import CONTENT_TYPES, cached_file_response, stored_file_response
from appliance.http.metrics import CONTENT_TYPE as METRICS_CONTENT_TYPE
from appliance.http.metrics import render_metrics
from appliance.store import MAX_LIST_LIMIT, valid_shot_id

router = APIRouter()

NO_STORE = {"Cache-Control": "no-store"}
REVALIDATE = {"Cache-Control": "no-cache"}


def _services(request: Request) -> Any:
    return request.app.state


def _meta_or_404(store: Any, shot_id: str) -> Dict[str, Any]:
    check_shot_id(shot_id)
    try:
        return store.get(shot_id)
    except KeyError:
        raise ApiError(404, f"no shot with id {shot_id!r}") from None


def _with_links(meta: Dict[str, Any]) -> Dict[str, Any]:
    base = f"/api/shots/{meta['id']}"
    return dict(meta, links={"self": base, "shot_json": base + "/shot.json", "x3d": base + "/shot.x3d",
                             "thumbnail": base + "/thumbnail.png", "viewer": f"/shots/{meta['id']}",
                             "tracks_csv": base + "/tracks.csv", "trajectory_png": base + "/trajectory.png",
                             "trajectory_svg": base + "/trajectory.svg"})


@router.get("/api/shots")
def list_shots(request: Request, limit: int = Query(20, ge=1, le=MAX_LIST_LIMIT),
               before: Optional[str] = Query(None, max_length=40)) -> JSONResponse:
    """Newest first, ``limit`` per page; ``next_before`` pages on (null on the last page)."""
    if before is not None and not valid_shot_id(before):
        raise ApiError(400, f"before must be a shot id like 20240131-235959-123 (got {before!r})")
    rows = _services(request).store.list(limit=limit, before=before)
    nxt = rows[-1]["id"] if len(rows) == limit else None
    return JSONResponse({"shots": [_with_links(m) for m in rows], "next_before": nxt}, headers=REVALIDATE)


def _latest_entry(svc: Any) -> Optional[Tuple[str, bytes]]:
    """(ETag, JSON body) of the newest shot, built once per store version (None: no shot)."""
    version = svc.store.version          # read first: what follows is at least this new
    cached = getattr(svc, "latest_cache", None)
    if cached is not None and cached[0] == version:
        return cached[1]
    meta = svc.store.latest()
    entry = None
    if meta is not None:
        body = json.dumps(_with_links(meta), separators=(",", ":")).encode("utf-8")
        entry = ('"' + hashlib.sha1(body).hexdigest()[:20] + '"', body)
    svc.latest_cache = (version, entry)
    return entry


@router.get("/api/shots/latest")
async def latest_shot(request: Request) -> Response:
    """The newest shot's metadata. Fifty phones polling it cost a dictionary lookup each: the
    body is built once per store change (on a worker thread), with an ETag for 304s."""
    svc = _services(request)
    cached = getattr(svc, "latest_cache", None)
    if cached is not None and cached[0] == svc.store.version:
        entry = cached[1]
    else:
        entry = await anyio.to_thread.run_sync(_latest_entry, svc)
    if entry is None:
        raise ApiError(404, "no shot has been played yet")
    etag, body = entry
    headers = dict(REVALIDATE, ETag=etag)
    inm = request.headers.get("if-none-match")
    if inm is not None and etag in [t.strip() for t in inm.split(",")]:
        return Response(status_code=304, headers=headers)
    return Response(body, media_type="application/json", headers=headers)


@router.get("/api/shots/{shot_id}")
def shot_meta(request: Request, shot_id: str) -> JSONResponse:
    return JSONResponse(_with_links(_meta_or_404(_services(request).store, shot_id)), headers=REVALIDATE)


def _stored_file(request: Request, shot_id: str, name: str) -> Response:
    svc = _services(request)
    version = svc.store.version
    _meta_or_404(svc.store, shot_id)
    try:
        path = svc.store.file_path(shot_id, name)
        response = stored_file_response(request, path, name, svc.file_cache)
    except (KeyError, FileNotFoundError):
        raise ApiError(404, f"shot {shot_id!r} has been deleted") from None
    svc.path_cache[(shot_id, name)] = (version, path)
    return response


@router.api_route("/api/shots/{shot_id}/{name}", methods=["GET", "HEAD"])
async def shot_file(request: Request, shot_id: str, name: str) -> Response:
    """shot.json, shot.x3d (model/x3d+xml) or thumbnail.png, with ETag and long caching.

    A file already served since the store last changed is answered from memory on the event
    loop (its bytes and gzip are in the file cache); anything else goes to a worker thread."""
    if name not in CONTENT_TYPES:
        raise ApiError(404, f"no file {name!r}; a shot has {', '.join(CONTENT_TYPES)}")
    svc = _services(request)
    hit = svc.path_cache.get((shot_id, name))
    if hit is not None and hit[0] == svc.store.version:
        response = cached_file_response(request, hit[1], name, svc.file_cache)
        if response is not None:
            return response
    return await anyio.to_thread.run_sync(_stored_file, request, shot_id, name)


def latest_x3d(request: Request) -> RedirectResponse:
    meta = _services(request).store.latest()
    if meta is None:
        raise ApiError(404, "no shot has been played yet")
    return RedirectResponse(f"/api/shots/{meta['id']}/shot.x3d", status_code=307, headers=NO_STORE)


def status_dict(svc: Any) -> Dict[str, Any]:
    """The /api/status body: the live status, the store's disk use and the newest shot."""
    snap = svc.status.snapshot()
    latest = svc.store.latest()
    out = {k: v for k, v in snap.items() if k != "last_frame_monotonic"}
    age = snap.get("last_frame_monotonic")
    out["last_frame_age_s"] = None if age is None else round(max(0.0, time.monotonic() - age), 3)
    out["frames_fresh"] = bool(svc.status.frames_fresh())
    if out.get("last_shot_id") is None and latest is not None:
        out["last_shot_id"] = latest["id"]
        out["last_shot_time"] = latest["created_at"]
    out["latest_shot_id"] = latest["id"] if latest else None
    out["disk"] = svc.store.disk_usage()
    out["admin_enabled"] = bool(svc.config.http.admin_token)
    # A synthetic table (synth:...) is a demonstration, never a camera: the viewer says so.
    out["synthetic"] = str(snap.get("source") or "").startswith("synth:")
    warn = getattr(svc.store, "clock_warning", None)
    out["clock_warning"] = warn() if callable(warn) else None
    return out


@router.get("/api/status")
def status(request: Request) -> JSONResponse:
    return JSONResponse(status_dict(_services(request)), headers=NO_STORE)


@router.get("/api/events")
async def events(request: Request) -> Response:
    """Server-sent events (appliance.http.events); ``Last-Event-ID`` brings a missed newest shot."""
    svc = _services(request)
    client = request.client.host if request.client else ""
    refused = svc.events.try_open(client)
    if refused is not None:
        raise ApiError(503, refused, {"Retry-After": "5"})
    last_event_id = request.headers.get("last-event-id")
    try:
        hello = await anyio.to_thread.run_sync(status_dict, svc)
        missed = await anyio.to_thread.run_sync(svc.events.missed_shot, last_event_id, hello.get("latest_shot_id"))
    except BaseException:
        svc.events.release(client)
        raise
    if missed is not None:
        missed = _with_links(missed)
    return StreamingResponse(svc.events.stream(request, hello, client, missed),
                             media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


@router.get("/healthz")
def healthz(request: Request) -> JSONResponse:
    """200 while frames arrive, 503 otherwise (a stalled or missing camera)."""
    st = _services(request).status
    fresh = st.frames_fresh()
    snap = st.snapshot()
    body = {"ok": bool(fresh), "camera_connected": bool(snap.get("camera_connected")),
            "synthetic": str(snap.get("source") or "").startswith("synth:")}
    if not fresh:
        body["error"] = "no frame from the camera in the last 2 s"
    return JSONResponse(body, status_code=200 if fresh else 503, headers=NO_STORE)


@router.get("/metrics")
def metrics(request: Request) -> PlainTextResponse:
    svc = _services(request)
    from appliance.http.health import system_metrics
    snap = svc.status.snapshot()
    text = render_metrics(snap, svc.status.frames_fresh(), svc.store.disk_usage(),
                          svc.request_counter.snapshot(), svc.events.clients)
    extra = svc.shot_metrics.render() if getattr(svc, "shot_metrics", None) is not None else []
    text += "\n".join(extra + system_metrics(snap)) + "\n"
    return PlainTextResponse(text, media_type=METRICS_CONTENT_TYPE, headers=NO_STORE)


__all__ = ["router", "status_dict"]
