"""The offline path: a recording (or a ``synth:`` shot) through the pipeline, as ``molt track``
tracks it. ``molt track``, the bench (real clips, the fingerprint) and the tests that track
recorded clips all come here, so they track alike and no library code lives in a CLI verb.

``pipeline_options(cfg)`` builds the pipeline's options from a config; ``track_source(url, cfg,
modality, options)`` runs a finite source through it: (ShotTrack, ShotPipeline), MoltError on
bad input.
"""
from typing import Any, Optional, Tuple

from appliance.config import MoltConfig, build_lens
from appliance.errors import MoltError
from appliance.sources import FrameSource, open_source, parse_url
from molt_core.table import Modality


def pipeline_options(cfg: MoltConfig, paper_faithful: bool = False, seed: Optional[int] = None):
    """PipelineOptions from a config: lens, manual corners, tracker settings given in the file."""
    from molt_core.pipeline import PipelineOptions
    try:
        lens = build_lens(cfg.lens)
    except ValueError as exc:
        raise MoltError(f"config: {exc}") from None
    corners = tuple(tuple(c) for c in cfg.baize.corners_px) if cfg.baize.corners_px else None
    return PipelineOptions(lens=lens, corners_px=corners, paper_faithful=paper_faithful or cfg.tracker.paper_faithful,
                           seed=cfg.tracker.seed if seed is None else seed, tracker=tracker_overrides(cfg))


def tracker_overrides(cfg: MoltConfig) -> Optional[Tuple[Tuple[str, Any], ...]]:
    """The [tracker] numbers a config file sets explicitly, as MoltParams overrides (None if none).

    Unset keys keep the parameters scaled to the table (the config's defaults are the paper's
    figures at 640x480, which MoltParams already scales)."""
    try:
        from dataclasses import fields

        from molt_core.tracker import MoltParams
        known = {f.name for f in fields(MoltParams)}
    except (ImportError, TypeError):
        return None
    chosen = sorted(k for k in cfg.tracker.model_fields_set if k not in ("paper_faithful", "seed"))
    out = []
    for k in chosen:
        if k not in known:
            raise MoltError(f"[tracker] {k}: not a parameter of this tracker (it has: {', '.join(sorted(known))})")
        out.append((k, getattr(cfg.tracker, k)))
    return tuple(out) or None


def progress_bar(total: Optional[int], label: str = "tracking"):
    from appliance.progress import Progress
    return Progress(label, total, "frames")


def open_recording(url: str, cfg: MoltConfig) -> FrameSource:
    scheme, rest, query = parse_url(url)
    if scheme == "synth" and "shots" not in query:
        url = url + ("&" if "?" in url else "?") + "shots=1"
    src = open_source(url, config=cfg.source)
    if not src.finite:
        src.close()
        raise MoltError(f"{url}: a live source has no end; molt track needs a recording (molt run tracks live shots)")
    return src


def track_source(url: str, cfg: MoltConfig, modality: Modality, options: Any, progress: bool = True,
                 max_frames: Optional[int] = None) -> Tuple[Any, Any]:
    """Run the pipeline over a finite source (its first ``max_frames`` frames if given):
    (ShotTrack, ShotPipeline). MoltError on bad input."""
    from molt_core.pipeline import track_stream
    src = open_recording(url, cfg)
    total = getattr(src, "announced_frames", None) or getattr(src, "n_frames", None)
    if max_frames is not None and total:
        total = min(total, max_frames)
    bar = progress_bar(total) if progress else None

    def frames():
        n = 0
        while max_frames is None or n < max_frames:
            f = src.read()
            if f is None:
                return
            n += 1
            yield f.image

    try:
        try:
            shot, pipe = track_stream(frames(), modality, src.fps, options, progress=bar)
        except ValueError as exc:  # BaizeNotFound, TooFewBalls, inconsistent frames, no frames
            raise MoltError(f"{url}: {exc}") from None
    finally:
        src.close()
        if bar is not None:
            bar.close()
    shot.extra["source"] = url
    return shot, pipe
