"""The progress line of the long commands: rate and ETA from a clock the test drives."""
import io

from appliance.progress import Progress, format_eta


class Tty(io.StringIO):
    def isatty(self):
        return True


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_rate_and_eta_follow_the_clock():
    clock, out = Clock(), Tty()
    p = Progress("tracking", 300, "frames", stream=out, clock=clock)
    clock.t += 3.0
    p(120)
    # 180 frames left at 40 a second: 4.5 s, shown to the second
    assert p.line(120) == "tracking [############                  ] 120/300 frames  40.0 frames/s  ETA 0:04"
    clock.t += 0.1
    p(125)  # within 0.2 s of the last line: not written
    clock.t += 4.4
    p(300)  # the last one is always written
    p.close()
    lines = out.getvalue().split("\r")[1:]
    assert len(lines) == 2 and lines[1].startswith("tracking [" + "#" * 30 + "] 300/300 frames  40.0 frames/s  ETA 0:00")
    assert out.getvalue().endswith("\n")


def test_slow_work_in_per_minute_and_unknown_totals():
    clock, out = Clock(), Tty()
    p = Progress("bench", 12, "clips", stream=out, clock=clock)
    clock.t += 90.0
    assert p.line(3) == "bench [#######                       ] 3/12 clips  2.0 clips/min  ETA 4:30"
    q = Progress("reading", None, "frames", stream=out, clock=clock)
    clock.t += 2.0
    assert q.line(50) == "reading 50 frames  25.0 frames/s"


def test_nothing_written_off_a_terminal():
    out = io.StringIO()
    p = Progress("tracking", 10, stream=out)
    p(5)
    p.close()
    assert out.getvalue() == ""


def test_format_eta():
    assert [format_eta(s) for s in (0, 7.4, 750, 3723)] == ["0:00", "0:07", "12:30", "1:02:03"]
