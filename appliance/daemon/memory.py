"""Keeping the daemon's resident memory to its working set (Linux; a no-op elsewhere).

Two things make the box's RSS much larger than what it uses:

- Frames are 0.9 MB each (640x480 BGR) and pass through rings by the hundred per shot. glibc
  serves blocks that large with mmap and returns them at once, but after the first such block
  is freed it raises its mmap threshold (up to 32 MB) and serves the next ones from its heaps,
  which keep the memory after the frames are gone. ``tune_malloc`` fixes the threshold below a
  frame's size (and caps the per-thread heaps), so a freed frame is returned to the kernel.
- Importing numba maps libllvmlite (about 180 MB) and LLVM's static initialisers touch most of
  it once: about 100 MB of file pages stay counted in RSS though nothing reads them again; cv2
  and FFmpeg's libraries do the same on a smaller scale. ``release_unused_pages`` drops this
  process's mappings of clean, read-only file pages (``madvise(MADV_DONTNEED)`` on mappings
  that are not writable and hold no private copy): pages still in use come back at once from
  the page cache (a minor fault), the rest stay out. Writable mappings, anonymous memory and
  any mapping with a private (copied-on-write) page are never touched, so no state is lost.

``resident_kb()`` reads VmRSS, RssAnon and RssFile of this process.
"""
import ctypes
import ctypes.util
import logging
import sys
from typing import Dict, Optional, Tuple

log = logging.getLogger(__name__)

M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
M_ARENA_MAX = -8
MADV_DONTNEED = 4
MMAP_THRESHOLD_BYTES = 256 * 1024     # a frame (0.9 MB) is always mmapped, hence returned when freed
TRIM_THRESHOLD_BYTES = 1024 * 1024
ARENA_MAX = 4

_libc: Optional[ctypes.CDLL] = None


def _glibc() -> Optional[ctypes.CDLL]:
    global _libc
    if _libc is None and sys.platform.startswith("linux"):
        try:
            lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            lib.mallopt  # glibc (musl has no mallopt/malloc_trim)
            lib.malloc_trim
        except (OSError, AttributeError):
            return None
        lib.madvise.argtypes = (ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int)
        lib.madvise.restype = ctypes.c_int
        _libc = lib
    return _libc


def tune_malloc() -> bool:
    """Fixed mmap/trim thresholds and at most ARENA_MAX heaps (see the module docstring).
    Call early, before the frame threads start. Returns whether glibc took the settings."""
    libc = _glibc()
    if libc is None:
        return False
    ok = all(libc.mallopt(opt, val) == 1 for opt, val in ((M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
                                                          (M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES),
                                                          (M_ARENA_MAX, ARENA_MAX)))
    if not ok:
        log.debug("mallopt refused a setting")
    return ok


def _clean_readonly_file_mappings(smaps_text: str) -> Tuple[Tuple[int, int, int], ...]:
    """(start, end, rss_kb) of private, non-writable, file-backed mappings without any private
    (anonymous) page, from /proc/self/smaps text."""
    out = []
    cur: Optional[list] = None

    def close(c: Optional[list]) -> None:
        if c is not None and c[3] and c[4] == 0 and c[5] > 0:
            out.append((c[0], c[1], c[5]))

    for line in smaps_text.splitlines():
        parts = line.split()
        if not parts:
            continue
        head = parts[0]
        if "-" in head and not head.endswith(":"):
            close(cur)
            lo, hi = (int(x, 16) for x in head.split("-"))
            perms = parts[1] if len(parts) > 1 else "----"
            path = parts[5] if len(parts) > 5 else ""
            eligible = (perms[1] == "-" and perms[3] == "p" and path.startswith("/")
                        and not path.startswith("/dev/") and not path.startswith("/memfd:"))
            cur = [lo, hi, perms, eligible, 0, 0]
        elif cur is not None and head in ("Anonymous:", "Swap:", "Locked:") and len(parts) > 1:
            cur[4] += int(parts[1])
        elif cur is not None and head == "Rss:" and len(parts) > 1:
            cur[5] = int(parts[1])
    close(cur)
    return tuple(out)


def release_unused_pages() -> Dict[str, int]:
    """Return freed heap memory to the kernel and drop this process's mappings of clean,
    read-only file pages (module docstring). Returns ``{"file_kb": ..., "mappings": ...}``:
    how much file-backed RSS was released; zeros where unsupported."""
    libc = _glibc()
    if libc is None:
        return {"file_kb": 0, "mappings": 0}
    libc.malloc_trim(0)
    try:
        with open("/proc/self/smaps", encoding="ascii", errors="replace") as fh:
            text = fh.read()
    except OSError:
        return {"file_kb": 0, "mappings": 0}
    kb = n = 0
    for lo, hi, rss in _clean_readonly_file_mappings(text):
        if libc.madvise(ctypes.c_void_p(lo), ctypes.c_size_t(hi - lo), MADV_DONTNEED) == 0:
            kb += rss
            n += 1
    return {"file_kb": kb, "mappings": n}


def resident_kb(pid: str = "self") -> Dict[str, int]:
    """VmRSS, RssAnon, RssFile (kB) of a process from /proc/PID/status ({} where unavailable)."""
    out: Dict[str, int] = {}
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                key = line.split(":", 1)[0]
                if key in ("VmRSS", "RssAnon", "RssFile", "VmHWM"):
                    out[key] = int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return {}
    return out
