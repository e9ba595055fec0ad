"""/metrics in the Prometheus text exposition format (version 0.0.4)."""
from typing import Any, Dict, List, Optional

from appliance.state import STATES

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"


def _escape(value: Any) -> str:
    return str(value).replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def _num(v: Any) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    return repr(float(v)) if isinstance(v, float) else str(int(v))


def render_metrics(status: Dict[str, Any], fresh: bool, disk: Dict[str, Any], requests: Dict[int, int],
                   sse_clients: int) -> str:
    """The metrics page from a status snapshot, the store's disk_usage(), response counts by
    status code and the number of open event streams."""
    out: List[str] = []

    def metric(name: str, kind: str, help_text: str, value: Any, labels: Optional[Dict[str, Any]] = None) -> None:
        out.append(f"# HELP {name} {help_text}")
        out.append(f"# TYPE {name} {kind}")
        if value is not None:
            out.append(f"{name}{_labels(labels)} {_num(value)}")

    metric("molt_frames_captured_total", "counter", "Frames delivered by the camera.", status.get("frames_captured", 0))
    metric("molt_frames_dropped_total", "counter", "Frames dropped because tracking fell behind.",
           status.get("frames_dropped", 0))
    metric("molt_frame_errors_total", "counter", "Frames the frame loop failed on (caught, logged, skipped).",
           status.get("frame_errors", 0))
    metric("molt_capture_fps", "gauge", "Camera frame rate (frames per second).", float(status.get("capture_fps") or 0.0))
    metric("molt_tracking_fps", "gauge", "Tracking frame rate (frames per second).",
           float(status.get("tracking_fps") or 0.0))
    metric("molt_camera_connected", "gauge", "1 while the camera is open.", bool(status.get("camera_connected")))
    metric("molt_frames_fresh", "gauge", "1 while frames keep arriving (what /healthz reports).", bool(fresh))
    if status.get("baize_confidence") is not None:
        metric("molt_baize_confidence", "gauge", "Confidence of the baize found in the frame (0-1).",
               float(status["baize_confidence"]))
    out.append("# HELP molt_state 1 for the shot detector's current state.")
    out.append("# TYPE molt_state gauge")
    for s in STATES:
        out.append(f'molt_state{{state="{s}"}} {1 if status.get("state") == s else 0}')
    metric("molt_shots_stored", "gauge", "Shots in the store.", disk.get("shots", 0))
    metric("molt_shots_pinned", "gauge", "Pinned shots in the store.", disk.get("pinned", 0))
    metric("molt_store_bytes", "gauge", "Bytes used by stored shots.", disk.get("bytes", 0))
    metric("molt_disk_free_bytes", "gauge", "Free bytes on the store's file system.", disk.get("free_bytes", 0))
    metric("molt_sse_clients", "gauge", "Open /api/events streams.", int(sse_clients))
    out.append("# HELP molt_http_responses_total HTTP responses sent, by status code.")
    out.append("# TYPE molt_http_responses_total counter")
    for code in sorted(requests):
        out.append(f'molt_http_responses_total{{code="{code}"}} {requests[code]}')
    metric("molt_info", "gauge", "Build and configuration of the box.", 1,
           {"version": status.get("version") or "", "modality": status.get("modality") or ""})
    return "\n".join(out) + "\n"


def _labels(labels: Optional[Dict[str, Any]]) -> str:
    if not labels:
        return ""
    return "{" + ",".join(f'{k}="{_escape(v)}"' for k, v in labels.items()) + "}"


__all__ = ["render_metrics", "CONTENT_TYPE"]
