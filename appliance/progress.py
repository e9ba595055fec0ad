"""One progress line for the long commands (track, simulate, bench): done/total, rate and ETA.

Written to stderr (stdout stays for results, JSON only with --json), only when stderr is a
terminal, at most five times a second, and ended with a newline by ``close()``::

    tracking [############                  ] 120/300 frames  41.2 frames/s  ETA 0:04
"""
import sys
import time
from typing import Callable, Optional, TextIO


def format_eta(seconds: float) -> str:
    """'0:07', '12:30', '1:02:03' for a duration in seconds (>= 0)."""
    s = int(round(max(0.0, seconds)))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """``p = Progress("tracking", total, "frames"); p(done) ...; p.close()``.

    total: the expected count, or None when unknown (then no bar and no ETA). stream: stderr by
    default; nothing is written unless it is a terminal. clock: seconds (monotonic), for tests.
    """

    def __init__(self, label: str, total: Optional[int], unit: str = "frames", stream: Optional[TextIO] = None,
                 clock: Callable[[], float] = time.monotonic, min_interval_s: float = 0.2) -> None:
        self.label = label
        self.total = int(total) if total else None
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.clock = clock
        self.min_interval_s = float(min_interval_s)
        self._t0 = clock()
        self._last: Optional[float] = None
        self._wrote = False

    def line(self, done: int) -> str:
        """The progress text for ``done`` items so far (no carriage return)."""
        elapsed = max(self.clock() - self._t0, 1e-9)
        rate = done / elapsed
        rate_text = f"{rate:.1f} {self.unit}/s" if rate >= 0.95 else f"{rate * 60:.1f} {self.unit}/min"
        if self.total:
            frac = min(done / self.total, 1.0)
            bar = "#" * int(frac * 30)
            eta = format_eta((self.total - done) / rate) if rate > 0 and done < self.total else format_eta(0)
            return f"{self.label} [{bar:<30}] {done}/{self.total} {self.unit}  {rate_text}  ETA {eta}"
        return f"{self.label} {done} {self.unit}  {rate_text}"

    def __call__(self, done: int) -> None:
        if not self.enabled:
            return
        now = self.clock()
        final = self.total is not None and done >= self.total
        if self._last is not None and now - self._last < self.min_interval_s and not final:
            return
        self._last = now
        self.stream.write("\r" + self.line(done) + "\033[K")
        self.stream.flush()
        self._wrote = True

    def close(self) -> None:
        if self.enabled and self._wrote:
            self.stream.write("\n")
            self.stream.flush()


__all__ = ["Progress", "format_eta"]
