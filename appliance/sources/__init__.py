"""Frame sources behind one small interface, chosen by a URL-like string.

``open_source(url)`` returns a ``FrameSource``: ``read()`` gives the next ``Frame`` (or None at
the end of a finite source, or once closed), ``fps``, ``frame_size`` (w, h) and ``close()``;
sources are context managers and iterable.

=========================================  =====================================================
``file:PATH[?fps=F]``                      any video OpenCV decodes; ``realtime=True`` paces it at
                                           its own frame rate (or F)
``frames:DIR[?fps=F]``                     the image files of a folder in natural order (20 fps)
``bgrdat:PATH[?w=W&h=H&fps=F]``            raw BGR24 frames back to back (the paper's BGR.dat;
                                           640x480 at 20 fps by default)
``synth:MODALITY[?seed=N&shots=K&tier=T]`` a live simulated table (``molt_core.sim.live``;
                                           also ``&w=&h=&fps=``, ``&style=club`` for
                                           club-like sessions); endless without ``shots``
``v4l2:/dev/videoN`` or a by-id path       a USB camera (see ``appliance.sources.live``)
``csi:N`` or ``gst:PIPELINE``              the Nano's CSI camera through a gst-launch-1.0 pipe
=========================================  =====================================================

A bare path is classified by what it is: a /dev path is a camera, a folder is ``frames:``, a
``.dat`` file is ``bgrdat:``, any other file is ``file:``. Bad input is a MoltError naming the
file and the problem; a finite source checks at its end that it delivered what it announced.
"""
from typing import Any, Callable, Optional

from appliance.errors import MoltError
from appliance.sources.base import (
    BGRDAT_SIZE,
    DEFAULT_FPS,
    FPS_OPTION,
    IMAGE_SUFFIXES,
    SCHEMES,
    SIZE_OPTION,
    Frame,
    FrameSource,
    classify_path,
    parse_url,
    query_options,
)
from appliance.sources.files import BgrDatSource, FramesDirSource, SynthSource, VideoFileSource

__all__ = ["BGRDAT_SIZE", "DEFAULT_FPS", "IMAGE_SUFFIXES", "SCHEMES", "BgrDatSource", "Frame", "FrameSource",
           "FramesDirSource", "SynthSource", "VideoFileSource", "classify_path", "open_source", "parse_url"]


def open_source(url: str, realtime: bool = False, config: Any = None,
                capture_factory: Optional[Callable[[str], Any]] = None) -> FrameSource:
    """Open a frame source by URL (see the module docstring).

    realtime: pace finite sources at their frame rate (cameras are always live).
    config: an ``appliance.config.SourceConfig`` whose camera settings (fourcc, size, fps,
    buffer, reopen backoff) are the defaults for ``v4l2:``/``csi:``; URL options override them.
    capture_factory: for ``v4l2:``, a callable(device path) -> a cv2.VideoCapture-like object
    (tests inject a fake camera).
    """
    scheme, rest, query = parse_url(url)
    if scheme == "file":
        q = query_options(query, url, {"fps": FPS_OPTION})
        return VideoFileSource(rest, realtime=realtime, fps=q.get("fps"), url=url)
    if scheme == "frames":
        q = query_options(query, url, {"fps": FPS_OPTION})
        return FramesDirSource(rest, realtime=realtime, fps=q.get("fps"), url=url)
    if scheme == "bgrdat":
        q = query_options(query, url, {"w": SIZE_OPTION, "h": SIZE_OPTION, "fps": FPS_OPTION})
        size = (q.get("w", BGRDAT_SIZE[0]), q.get("h", BGRDAT_SIZE[1]))
        return BgrDatSource(rest, size=size, fps=q.get("fps", DEFAULT_FPS), realtime=realtime, url=url)
    if scheme == "synth":
        q = query_options(query, url, {"seed": (int, 0, 2 ** 31 - 1), "shots": (int, 1, 100), "tier": (str, 0, 0),
                                "w": (int, 64, 4096), "h": (int, 48, 4096), "fps": (float, 5.0, 240.0),
                                "style": (str, 0, 0)})
        tier = q.get("tier", "realistic")
        if tier not in ("clean", "realistic", "hard", "looks"):
            raise MoltError(f"source {url!r}: tier {tier!r} not one of clean, realistic, hard, looks")
        style = q.get("style", "calm")
        if style not in ("calm", "club"):
            raise MoltError(f"source {url!r}: style {style!r} not one of calm, club")
        size = (q.get("w", 640), q.get("h", 480))
        return SynthSource(rest or "snooker", seed=q.get("seed", 0), shots=q.get("shots"), tier=tier,
                           realtime=realtime, url=url, frame_size=size, fps=q.get("fps", DEFAULT_FPS), style=style)
    from appliance.sources import live
    if scheme == "v4l2":
        return live.open_v4l2(rest, query, url, config, capture_factory)
    return live.open_gst(scheme, rest, query, url, config)
