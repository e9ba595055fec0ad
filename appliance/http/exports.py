"""Export routes: a shot's tracks as CSV, its trajectory picture (PNG, SVG), and the molt-shot/1
JSON Schema. Built from the stored shot.json on a worker thread (plain ``def`` handlers); a
stored shot never changes under its id, so each answer carries a strong ETag and long caching."""
import io
import json
from pathlib import Path
from typing import Any, Dict, Tuple

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from appliance.exports.picture import trajectory_png, trajectory_svg
from appliance.exports.tracks_csv import tracks_csv
from appliance.http.errors import ApiError, check_shot_id
from appliance.http.files import CACHE_CONTROL, etag_for

router = APIRouter()

SCHEMA_PATH = Path(__file__).resolve().parents[1] / "schemas" / "molt-shot-1.schema.json"
SCHEMA_URL = "/api/schema/molt-shot-1.json"


def _shot(request: Request, shot_id: str) -> Tuple[Dict[str, Any], str]:
    """(shot.json dict, its ETag) or a 404 naming the shot."""
    check_shot_id(shot_id)
    store = request.app.state.store
    try:
        store.get(shot_id)
        path = store.file_path(shot_id, "shot.json")
        return json.loads(path.read_text(encoding="utf-8")), etag_for(path)
    except (KeyError, FileNotFoundError):
        raise ApiError(404, f"no shot with id {shot_id!r}") from None


def _answer(request: Request, etag: str, variant: str, make: Any, media_type: str,
            filename: str) -> Response:
    tag = etag[:-1] + "-" + variant + '"'
    headers = {"ETag": tag, "Cache-Control": CACHE_CONTROL, "Content-Disposition": f'inline; filename="{filename}"'}
    inm = request.headers.get("if-none-match")
    if inm is not None and tag in [t.strip() for t in inm.split(",")]:
        return Response(status_code=304, headers=headers)
    return Response(make(), media_type=media_type, headers=headers)


@router.get("/api/shots/{shot_id}/tracks.csv", response_class=Response,
            responses={200: {"content": {"text/csv": {}}, "description": "one row per ball per tracked frame"}})
def shot_tracks_csv(request: Request, shot_id: str) -> Response:
    """The shot's tracks: frame, t_s, ball, colour, x_px, y_px, x_mm, y_mm, z_mm, state, uncertain."""
    record, etag = _shot(request, shot_id)
    return _answer(request, etag, "csv", lambda: tracks_csv(record).encode("utf-8"), "text/csv; charset=utf-8",
                   f"{shot_id}-tracks.csv")


@router.get("/api/shots/{shot_id}/trajectory.png", response_class=Response,
            responses={200: {"content": {"image/png": {}}, "description": "the trajectory picture"}})
def shot_trajectory_png(request: Request, shot_id: str,
                        width_px: int = Query(1024, ge=160, le=4096)) -> Response:
    """Paths, pockets and events on the table, ``width_px`` wide."""
    record, etag = _shot(request, shot_id)
    return _answer(request, etag, f"png{width_px}", lambda: trajectory_png(record, width_px), "image/png",
                   f"{shot_id}-trajectory.png")


@router.get("/api/shots/{shot_id}/trajectory.svg", response_class=Response,
            responses={200: {"content": {"image/svg+xml": {}}, "description": "the trajectory picture"}})
def shot_trajectory_svg(request: Request, shot_id: str) -> Response:
    """Paths, pockets and events on the table; user units are table millimetres."""
    record, etag = _shot(request, shot_id)
    return _answer(request, etag, "svg", lambda: trajectory_svg(record).encode("utf-8"), "image/svg+xml",
                   f"{shot_id}-trajectory.svg")


@router.get("/api/shots/{shot_id}/qr.svg", response_class=Response,
            responses={200: {"content": {"image/svg+xml": {}}, "description": "QR code of the shot's page"}})
def shot_qr_svg(request: Request, shot_id: str) -> Response:
    """A QR code (SVG) of the shot's viewer page at the address the phone reached the box by."""
    check_shot_id(shot_id)
    try:
        request.app.state.store.get(shot_id)
    except KeyError:
        raise ApiError(404, f"no shot with id {shot_id!r}") from None
    url = shot_page_url(request, shot_id)
    return Response(qr_svg(url), media_type="image/svg+xml",
                    headers={"Cache-Control": "no-cache", "X-Molt-Url": url})


def shot_page_url(request: Request, shot_id: str) -> str:
    """http://<the Host the request came to>/shots/<id>."""
    return str(request.base_url).rstrip("/") + "/shots/" + shot_id


def qr_svg(text: str) -> bytes:
    """An SVG QR code of ``text`` (segno: pure Python; error correction M, 4-module quiet zone)."""
    import segno
    out = io.BytesIO()
    segno.make(text, error="m", micro=False).save(out, kind="svg", scale=4, border=4, dark="#000", light="#fff",
                                                 xmldecl=False, svgns=True, title="QR code of " + text)
    return out.getvalue()


@router.get(SCHEMA_URL, response_class=Response,
            responses={200: {"content": {"application/schema+json": {}}, "description": "JSON Schema of shot.json"}})
def shot_schema() -> Response:
    """The JSON Schema (2020-12) every shot.json validates against."""
    return Response(SCHEMA_PATH.read_bytes(), media_type="application/schema+json",
                    headers={"Cache-Control": "no-cache"})


__all__ = ["router", "SCHEMA_PATH", "SCHEMA_URL"]
