"""The box's daemon: a camera's frames in, shots on the phones out.

- ``service``: ``Daemon`` (threads, HTTP server, systemd notify, signals, the panel);
- ``capture``: the camera thread; ``frame_loop``: every frame through the shot detector and to
  the tracker; ``differencing``: frame differencing (the picture's and the balls' windows' motion);
  ``shots``: the shot detector (when a shot starts and ends, bumps, hand moves);
- ``tracking``: the tracking worker (the pipeline on a shot's frames, the table state carried
  over), ``messages`` its messages and results; ``analysis``: the shot analysis on a budget;
- ``warmup``: every kernel compiled before the box arms; ``sdnotify``: systemd's notify socket;
  ``memory``: the resident memory figures.

The package's face is ``Daemon``, ``ListenError``, ``source_plan`` and ``default_pipeline_factory``,
loaded from ``service`` when first asked for: importing one small module of the package (``memory``,
``sdnotify``) does not import the whole daemon (OpenCV, the tracker, the HTTP server).
"""
from typing import Any

__all__ = ["Daemon", "ListenError", "default_pipeline_factory", "source_plan"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from appliance.daemon import service
        return getattr(service, name)
    raise AttributeError(f"module 'appliance.daemon' has no attribute {name!r}")
