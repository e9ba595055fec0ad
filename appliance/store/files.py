"""The shot store's on-disk conventions: file names, ids, durable writes, listing metadata.

Pure helpers shared by ``appliance.store`` (no state). Ids sort by time:
``YYYYmmdd-HHMMSS-fff`` in UTC, plus ``-N`` when two saves share a millisecond; the id form
admits no path separator or dot, so a valid id can never name a path outside the store.
"""
import datetime as _dt
import json
import os
import re
from pathlib import Path
from typing import Any, Dict

FILES = ("shot.json", "shot.x3d", "thumbnail.png")
META = "meta.json"
SHOT_ID_RE = re.compile(r"^[0-9]{8}-[0-9]{6}-[0-9]{3}(?:-[0-9]{1,4})?$")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SUMMARY_MAX_CHARS = 4096


def valid_shot_id(shot_id: Any) -> bool:
    """True when ``shot_id`` has the store's id form (so it can never name a path outside)."""
    return isinstance(shot_id, str) and SHOT_ID_RE.match(shot_id) is not None


def fsync_dir(path: Path) -> None:
    """fsync a directory, so a rename or a new entry in it survives a power cut."""
    fd = os.open(str(path), os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_file_durably(path: Path, data: bytes) -> None:
    """Write ``data`` to a new file at ``path`` and fsync it (the store's one writer)."""
    with open(str(path), "xb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def utc_iso(t: float) -> str:
    """Unix time (s) as ISO 8601 UTC with milliseconds: 2024-01-31T23:59:59.123Z."""
    d = _dt.datetime.fromtimestamp(t, tz=_dt.timezone.utc)
    return d.strftime("%Y-%m-%dT%H:%M:%S.") + f"{d.microsecond // 1000:03d}Z"


def id_base(t: float) -> str:
    """The id of a shot at Unix time ``t`` (s), before any collision suffix."""
    d = _dt.datetime.fromtimestamp(t, tz=_dt.timezone.utc)
    return d.strftime("%Y%m%d-%H%M%S-") + f"{d.microsecond // 1000:03d}"


def id_time(shot_id: str) -> float:
    """Unix time (s) encoded in a valid id."""
    d = _dt.datetime.strptime(shot_id[:19], "%Y%m%d-%H%M%S-%f").replace(tzinfo=_dt.timezone.utc)
    return d.timestamp()


def shot_metadata(shot_dict: Dict[str, Any]) -> Dict[str, Any]:
    """The listing fields of a molt-shot/1 dict (everything but id, created_at, pinned, bytes)."""
    balls = shot_dict.get("balls") or []
    n_potted = sum(1 for b in balls if any(p.get("state") == "potted" for p in b.get("track", ())))
    frames = [p["frame"] for b in balls for p in b.get("track", ()) if "frame" in p]
    fps = float(shot_dict.get("fps") or 0.0)
    start = shot_dict.get("start_frame", min(frames) if frames else None)
    end = shot_dict.get("end_frame", max(frames) if frames else None)
    if start is not None and end is not None and fps > 0:
        duration = (int(end) - int(start)) / fps
    elif fps > 0:
        duration = int(shot_dict.get("n_frames") or 0) / fps
    else:
        duration = None
    meta: Dict[str, Any] = {
        "modality": shot_dict.get("modality"), "n_balls": len(balls), "n_potted": int(n_potted),
        "start_frame": None if start is None else int(start), "end_frame": None if end is None else int(end),
        "duration_s": None if duration is None else round(float(duration), 3),
        "fps": fps, "n_frames": int(shot_dict.get("n_frames") or 0),
    }
    summary = shot_dict.get("summary")
    if isinstance(summary, dict) and len(json.dumps(summary)) <= SUMMARY_MAX_CHARS:
        meta["summary"] = summary
    analysis = shot_dict.get("analysis")
    if isinstance(analysis, dict) and isinstance(analysis.get("state"), str):
        # "partial": stored before the analysis finished (raw tracks), "complete" once it did
        meta["analysis"] = analysis["state"]
        meta["revision"] = int(analysis.get("revision") or 1)
    reason = shot_dict.get("end_reason")
    if isinstance(reason, str):
        meta["end_reason"] = reason
    cut = shot_dict.get("cut")
    if reason == "max_duration" and isinstance(cut, dict) and isinstance(cut.get("limit_s"), (int, float)):
        meta["cut_at_s"] = float(cut["limit_s"])  # stored cut at the store's limit: the listing says so
    for key in ("wall_start", "wall_end", "started_at", "ended_at"):
        if key in shot_dict and isinstance(shot_dict[key], (str, int, float)):
            meta[key] = shot_dict[key]
    return meta


def shot_blobs(what: str, shot_dict: Dict[str, Any], x3d_text: str, thumbnail_png: bytes) -> Dict[str, bytes]:
    """The bytes of shot.json, shot.x3d and thumbnail.png, every input checked (ValueError
    naming ``what`` and the input)."""
    from molt_core.shot import SCHEMA, ShotFormatError, shot_from_dict
    try:
        shot_from_dict(shot_dict)
    except ShotFormatError as exc:
        raise ValueError(f"{what}: shot_dict is not a valid {SCHEMA} shot: {exc}") from None
    if not isinstance(x3d_text, str) or "<X3D" not in x3d_text[:4096]:
        raise ValueError(f"{what}: x3d_text must be X3D XML text (no <X3D element in its first 4 KiB)")
    if not isinstance(thumbnail_png, (bytes, bytearray)) or not bytes(thumbnail_png[:8]) == PNG_SIGNATURE:
        raise ValueError(f"{what}: thumbnail_png must be PNG bytes (bad signature)")
    return {"shot.json": json.dumps(shot_dict, separators=(",", ":")).encode("utf-8"),
            "shot.x3d": x3d_text.encode("utf-8"), "thumbnail.png": bytes(thumbnail_png)}


def finish_cut_updates(tmp_dir: Path, shots_dir: Path) -> None:
    """Finish updates a crash cut between their two renames (``ShotStore.update``): a whole
    ``tmp/<id>.next.<pid>.<token>`` folder whose shot is missing from ``shots/`` is put in place,
    else a ``.prev`` one (the old version) is put back. Folders of live processes are left."""
    import logging
    for kind in ("next", "prev"):
        for p in sorted(tmp_dir.glob(f"*.{kind}.*.*")):
            parts = p.name.split(".")
            if len(parts) != 4 or not parts[2].isdigit() or not valid_shot_id(parts[0]):
                continue
            if int(parts[2]) != os.getpid() and pid_alive(int(parts[2])):
                continue
            home = shots_dir / parts[0]
            if not home.exists() and p.is_dir() and all((p / n).is_file() for n in FILES + (META,)):
                logging.getLogger("appliance.store").warning(
                    "shot %s: finishing an update cut short (%s version put in place)", parts[0],
                    "new" if kind == "next" else "old")
                os.rename(str(p), str(home))
                fsync_dir(shots_dir)


def pid_alive(pid: int) -> bool:
    """True when a process with this id exists (for the leftover-temporary-folder check)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


__all__ = ["FILES", "META", "SHOT_ID_RE", "PNG_SIGNATURE", "valid_shot_id", "fsync_dir", "write_file_durably",
           "utc_iso", "id_base", "id_time", "shot_metadata", "shot_blobs", "finish_cut_updates", "pid_alive"]
