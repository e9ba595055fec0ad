"""appliance.daemon.memory: which mappings are released, and that nothing breaks after it."""
import sys
from pathlib import Path

import numpy as np
import pytest

from appliance.daemon import memory as dm

SMAPS = """\
55d0c0000000-55d0c0100000 r--p 00000000 08:01 100 /usr/bin/python3.11
Rss:                 512 kB
Anonymous:             0 kB
Swap:                  0 kB
7f0000000000-7f0000400000 r-xp 00010000 08:01 200 /venv/llvmlite/binding/libllvmlite.so
Rss:                4096 kB
Anonymous:             0 kB
Swap:                  0 kB
7f0000400000-7f0000500000 r--p 00410000 08:01 200 /venv/llvmlite/binding/libllvmlite.so
Rss:                1024 kB
Anonymous:           256 kB
Swap:                  0 kB
7f0000500000-7f0000600000 rw-p 00510000 08:01 200 /venv/llvmlite/binding/libllvmlite.so
Rss:                1024 kB
Anonymous:          1024 kB
7f0000600000-7f0000700000 rw-p 00000000 00:00 0
Rss:                1024 kB
Anonymous:          1024 kB
7f0000700000-7f0000800000 r--s 00000000 08:01 300 /dev/shm/x
Rss:                1024 kB
Anonymous:             0 kB
7f0000800000-7f0000900000 r-xp 00000000 00:00 0                          [vdso]
Rss:                   8 kB
Anonymous:             0 kB
7f0000900000-7f0000a00000 r-xp 00000000 08:01 400 /usr/lib/libc.so.6
Rss:                   0 kB
Anonymous:             0 kB
"""


def test_only_clean_read_only_private_file_mappings_are_chosen():
    got = dm._clean_readonly_file_mappings(SMAPS)
    # the executable's and llvmlite's text; not llvmlite's RELRO (it holds relocated copies),
    # its data, anonymous memory, a shared mapping, the vdso or a mapping with nothing resident
    assert got == ((0x55d0c0000000, 0x55d0c0100000, 512), (0x7f0000000000, 0x7f0000400000, 4096))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc and /proc")
def test_release_drops_file_pages_and_the_libraries_still_work():
    import cv2
    from numba import njit

    @njit(nogil=True, cache=False)
    def total(a):
        return a.sum()

    img = (np.arange(480 * 640 * 3) % 251).astype(np.uint8).reshape(480, 640, 3)
    before = (cv2.resize(img, (320, 240), interpolation=cv2.INTER_AREA), total(np.arange(10.0)))
    rss = dm.resident_kb()
    freed = dm.release_unused_pages()
    after_rss = dm.resident_kb()
    assert freed["mappings"] > 0 and freed["file_kb"] > 0
    assert after_rss["RssFile"] < rss["RssFile"]
    # pages come back from the page cache as the code runs again; results are unchanged
    again = (cv2.resize(img, (320, 240), interpolation=cv2.INTER_AREA), total(np.arange(10.0)))
    assert np.array_equal(before[0], again[0]) and before[1] == again[1] == 45.0

    @njit(nogil=True, cache=False)
    def compiled_after(a):  # LLVM itself still works (a compile after the release)
        return (a * 2).sum()

    assert compiled_after(np.arange(4.0)) == 12.0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc")
def test_tune_malloc_returns_freed_frames_at_once():
    # In a child: glibc's settings are per process. Frames interleaved with small objects that
    # outlive them (the heap's top stays pinned): untuned, glibc keeps the frames' memory after
    # the first freed frame raised its mmap threshold; tuned, each frame is returned when freed.
    import subprocess
    code = """
import sys, numpy as np
from appliance.daemon import memory as dm
if sys.argv[1] == "tuned":
    assert dm.tune_malloc()
np.ones((480, 640, 3), np.uint8)
frames, pins = [], []
for k in range(40):
    frames.append(np.full((480, 640, 3), k, np.uint8))
    pins.append(bytearray(2000))
held = dm.resident_kb()["RssAnon"]
del frames
print(held - dm.resident_kb()["RssAnon"])
"""
    freed = {}
    for mode in ("untuned", "tuned"):
        r = subprocess.run([sys.executable, "-c", code, mode], capture_output=True, text=True, timeout=60,
                           cwd=str(Path(__file__).resolve().parents[3]))
        assert r.returncode == 0, r.stderr
        freed[mode] = int(r.stdout.strip())
    assert freed["tuned"] > 30 * 1024 > freed["untuned"], freed   # 40 frames are 36 MB
