import sys
import threading

import cv2
import numpy as np
import pytest

from appliance.errors import MoltError
from appliance.sources import classify_path, open_source, parse_url
from appliance.sources.live import PipeCapture, ReopeningSource, fourcc_name, open_v4l2


def _frames(n, size=(64, 48)):
    w, h = size
    out = []
    for i in range(n):
        img = np.zeros((h, w, 3), np.uint8)
        img[:, :, 1] = 40 + 5 * i
        cv2.circle(img, (8 + 3 * i, h // 2), 5, (255, 255, 255), -1)
        out.append(img)
    return out


def _write_avi(path, frames, fps=20.0):
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    for f in frames:
        vw.write(f)
    vw.release()


# --- URL parsing -------------------------------------------------------------------------------

def test_bare_paths_are_classified_by_what_they_are(tmp_path):
    (tmp_path / "dir").mkdir()
    (tmp_path / "BGR.dat").write_bytes(b"")
    (tmp_path / "clip.mp4").write_bytes(b"")
    assert classify_path(str(tmp_path / "dir")) == "frames"
    assert classify_path(str(tmp_path / "BGR.dat")) == "bgrdat"
    assert classify_path(str(tmp_path / "clip.mp4")) == "file"
    assert classify_path("/dev/video0") == "v4l2"
    assert classify_path("/dev/v4l/by-id/usb-cam-video-index0") == "v4l2"
    assert parse_url("synth:snooker?seed=3&shots=2") == ("synth", "snooker", {"seed": "3", "shots": "2"})
    assert parse_url("bgrdat:/x/BGR.dat?w=320&h=240")[2] == {"w": "320", "h": "240"}


def test_unknown_scheme_and_options_are_errors(tmp_path):
    with pytest.raises(MoltError, match="unknown scheme 'rtsp'"):
        open_source("rtsp://camera/stream")
    p = tmp_path / "a.dat"
    p.write_bytes(bytes(640 * 480 * 3))
    with pytest.raises(MoltError, match="unknown option 'width'"):
        open_source(f"bgrdat:{p}?width=3")
    with pytest.raises(MoltError, match=r"fps=0 out of range"):
        open_source(f"bgrdat:{p}?fps=0")
    with pytest.raises(MoltError, match="not a valid int"):
        open_source(f"bgrdat:{p}?w=abc")
    with pytest.raises(MoltError, match="empty source"):
        open_source("")


# --- video files -------------------------------------------------------------------------------

def test_video_file_reads_every_frame(tmp_path):
    frames = _frames(12)
    _write_avi(tmp_path / "clip.avi", frames, fps=25.0)
    with open_source(str(tmp_path / "clip.avi")) as src:
        assert src.fps == pytest.approx(25.0) and src.frame_size == (64, 48) and src.finite
        got = list(src)
    assert [f.index for f in got] == list(range(12))
    assert all(got[i].t_monotonic <= got[i + 1].t_monotonic for i in range(11))
    # MJPEG is lossy: the frames are close to what was written, and in order.
    for f, ref in zip(got, frames):
        assert np.abs(f.image.astype(int) - ref.astype(int)).mean() < 6.0
    assert src.read() is None


def test_video_file_realtime_and_fps_override(tmp_path):
    _write_avi(tmp_path / "clip.avi", _frames(3))
    with open_source(f"file:{tmp_path / 'clip.avi'}?fps=200", realtime=True) as src:
        assert src.fps == 200.0
        assert len(list(src)) == 3


def test_unreadable_and_truncated_videos_are_errors(tmp_path):
    with pytest.raises(MoltError, match="no such video file"):
        open_source(f"file:{tmp_path / 'missing.avi'}")
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"not a video" * 100)
    with pytest.raises(MoltError, match=r"junk\.mp4: cannot open as a video"):
        open_source(str(junk))
    _write_avi(tmp_path / "full.avi", _frames(30))
    data = (tmp_path / "full.avi").read_bytes()
    (tmp_path / "cut.avi").write_bytes(data[: len(data) * 6 // 10])
    src = open_source(str(tmp_path / "cut.avi"))
    with pytest.raises(MoltError, match=r"cut\.avi: truncated or corrupt video: decoded \d+ of the 30 frames"):
        for _ in src:
            pass


# --- folders of frames -------------------------------------------------------------------------

def test_frames_folder_natural_order_and_fps(tmp_path):
    frames = _frames(11)
    for i, f in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), f)
    (tmp_path / "notes.txt").write_text("ignored")
    with open_source(f"frames:{tmp_path}?fps=30") as src:
        assert src.fps == 30.0 and src.frame_size == (64, 48)
        got = list(src)
    assert len(got) == 11
    for f, ref in zip(got, frames):                 # f10 after f9 (natural order), PNG lossless
        assert np.array_equal(f.image, ref)
    assert open_source(str(tmp_path)).fps == 20.0   # the default


def test_frames_folder_errors(tmp_path):
    with pytest.raises(MoltError, match="empty folder"):
        open_source(f"frames:{tmp_path}")
    cv2.imwrite(str(tmp_path / "1.png"), _frames(1)[0])
    cv2.imwrite(str(tmp_path / "2.png"), _frames(1, size=(32, 32))[0])
    src = open_source(str(tmp_path))
    src.read()
    with pytest.raises(MoltError, match=r"2\.png: image is 32x32, the first was 64x48"):
        src.read()
    (tmp_path / "2.png").write_bytes(b"garbage")
    src = open_source(str(tmp_path))
    src.read()
    with pytest.raises(MoltError, match=r"2\.png: cannot read image"):
        src.read()


# --- raw BGR.dat -------------------------------------------------------------------------------

def test_bgrdat_frames_and_size_override(tmp_path):
    frames = _frames(4, size=(40, 30))
    p = tmp_path / "BGR.dat"
    p.write_bytes(b"".join(f.tobytes() for f in frames))
    with open_source(f"bgrdat:{p}?w=40&h=30&fps=10") as src:
        assert src.frame_size == (40, 30) and src.fps == 10.0
        got = list(src)
    assert len(got) == 4 and all(np.array_equal(a.image, b) for a, b in zip(got, frames))
    default = tmp_path / "d.dat"
    default.write_bytes(bytes(640 * 480 * 3 * 2))
    with open_source(str(default)) as src:
        assert src.frame_size == (640, 480) and src.fps == 20.0 and len(list(src)) == 2


def test_bgrdat_not_whole_frames_names_file_and_sizes(tmp_path):
    p = tmp_path / "BGR.dat"
    p.write_bytes(bytes(640 * 480 * 3 + 100))
    with pytest.raises(MoltError) as exc:
        open_source(str(p))
    msg = str(exc.value)
    assert str(p) in msg and "921700 bytes" in msg and "640x480" in msg and "921600 bytes each" in msg
    assert "100 bytes left over" in msg
    (tmp_path / "e.dat").write_bytes(b"")
    with pytest.raises(MoltError, match="empty file"):
        open_source(str(tmp_path / "e.dat"))


# --- live sources: reopen logic with a fake camera ---------------------------------------------

class FakeCamera:
    """A cv2.VideoCapture stand-in playing a script: 'ok', 'fail' (no frame), 'small' (wrong size)."""

    def __init__(self, script, opened=True, size=(64, 48), log=None):
        self.script, self.opened, self.size = list(script), opened, size
        self.props = {}
        self.released = False
        self.log = log if log is not None else []

    def isOpened(self):  # noqa: N802
        return self.opened

    def set(self, prop, value):
        self.props[prop] = value
        return True

    def get(self, prop):
        return self.props.get(prop, 0.0)

    def read(self):
        step = self.script.pop(0) if self.script else "fail"
        self.log.append(step)
        if step == "ok":
            return True, np.zeros((self.size[1], self.size[0], 3), np.uint8)
        if step == "small":
            return True, np.zeros((10, 10, 3), np.uint8)
        return False, None

    def release(self):
        self.released = True


def test_reopening_source_survives_open_failures_unplug_and_wrong_sizes():
    cams = [FakeCamera([], opened=False), FakeCamera([], opened=False),
            FakeCamera(["ok", "ok", "fail", "fail", "fail"]),          # unplugged after two frames
            FakeCamera(["small", "ok", "small", "small", "small"]),    # one bad frame is tolerated
            FakeCamera(["ok"] * 3)]
    opened = []

    def opener():
        cam = cams.pop(0)
        opened.append(cam)
        return cam

    sleeps = []
    src = ReopeningSource("v4l2:fake", opener, (64, 48), 20.0, backoff_max_s=4.0, sleep=sleeps.append)
    got = [src.read() for _ in range(6)]
    assert [f.index for f in got] == list(range(6))
    assert all(f.image.shape == (48, 64, 3) for f in got)
    st = src.stats()
    assert st["opens"] == 3 and st["reopens"] == 2 and st["open_failures"] == 2
    assert st["read_failures"] == 3 and st["wrong_size"] == 4 and st["frames"] == 6
    # Backoff doubles while failing and starts again after frames arrived.
    assert sleeps == [0.5, 1.0, 0.5, 0.5]
    assert opened[2].released and opened[3].released
    src.close()
    assert opened[4].released and src.read() is None


def test_live_frame_indices_count_the_frames_the_camera_threw_away():
    # 20 fps: read on time, with jitter, then 150 ms late (two frames gone), then a 1 s outage
    times = iter([10.0, 10.05, 10.11, 10.14, 10.29, 10.34, 11.34])
    src = ReopeningSource("v4l2:fake", lambda: FakeCamera(["ok"] * 10), (64, 48), 20.0, sleep=lambda s: None,
                          clock=lambda: next(times))
    got = [src.read() for _ in range(7)]
    assert [f.index for f in got] == [0, 1, 2, 3, 6, 7, 27]
    assert [f.t_monotonic for f in got][:2] == [10.0, 10.05]
    src.close()


def test_reopening_source_backoff_is_capped_and_close_unblocks_a_reader():
    sleeps = []
    stop_after = threading.Event()

    def opener():
        if len(sleeps) >= 8:
            stop_after.set()
        return FakeCamera([], opened=False)

    src = ReopeningSource("v4l2:none", opener, (64, 48), 20.0, backoff_max_s=3.0,
                          sleep=lambda s: (sleeps.append(s), stop_after.wait(0.01)))
    result = []
    t = threading.Thread(target=lambda: result.append(src.read()))
    t.start()
    stop_after.wait(5.0)
    src.close()
    t.join(5.0)
    assert not t.is_alive() and result == [None]
    assert sleeps[:5] == [0.5, 1.0, 2.0, 3.0, 3.0]


def test_open_v4l2_sets_and_reads_back_the_settings(caplog):
    cam = FakeCamera(["ok"])
    paths = []

    def factory(path):
        paths.append(path)
        return cam

    with caplog.at_level("INFO", logger="appliance.sources.live"):
        src = open_v4l2("/dev/video7", {"fourcc": "yuyv", "w": "64", "h": "48", "buffer": "2"}, "v4l2:/dev/video7",
                        capture_factory=factory)
        frame = src.read()
    assert frame is not None and frame.image.shape == (48, 64, 3)
    assert paths == ["/dev/video7"]
    assert fourcc_name(cam.props[cv2.CAP_PROP_FOURCC]) == "YUYV"
    assert cam.props[cv2.CAP_PROP_FRAME_WIDTH] == 64 and cam.props[cv2.CAP_PROP_BUFFERSIZE] == 2
    assert cam.props[cv2.CAP_PROP_FPS] == 20.0
    assert any("YUYV 64x48" in r.getMessage() for r in caplog.records)
    src.close()
    with pytest.raises(MoltError, match="fourcc 'H264' not one of MJPG, YUYV"):
        open_v4l2("/dev/video0", {"fourcc": "H264"}, "v4l2:/dev/video0", capture_factory=factory)
    with pytest.raises(MoltError, match=r"buffer=3 out of range \[1, 2\]"):
        open_v4l2("/dev/video0", {"buffer": "3"}, "v4l2:/dev/video0", capture_factory=factory)


def test_open_source_v4l2_uses_config_defaults():
    from appliance.config import SourceConfig
    seen = []
    cam = FakeCamera(["ok"], size=(320, 240))
    src = open_source("v4l2:/dev/video3", config=SourceConfig(width_px=320, height_px=240, fps=15.0),
                      capture_factory=lambda p: seen.append(p) or cam)
    assert src.frame_size == (320, 240) and src.fps == 15.0 and not src.finite
    assert src.read().image.shape == (240, 320, 3)
    src.close()


def test_open_v4l2_without_config_takes_the_source_sections_defaults():
    """A bare camera URL (no config) asks for what the [source] section defaults to, not an
    older hard-coded mode."""
    from appliance.config import SourceConfig
    want = SourceConfig()
    cam = FakeCamera(["ok"], size=(want.width_px, want.height_px))
    src = open_v4l2("/dev/video5", {}, "v4l2:/dev/video5", capture_factory=lambda p: cam)
    assert src.read() is not None
    assert fourcc_name(cam.props[cv2.CAP_PROP_FOURCC]) == want.fourcc == "YUYV"
    assert cam.props[cv2.CAP_PROP_FRAME_WIDTH] == want.width_px and cam.props[cv2.CAP_PROP_FPS] == want.fps
    assert cam.props[cv2.CAP_PROP_BUFFERSIZE] == want.buffer_frames
    src.close()


def test_pipe_capture_reads_raw_frames_from_a_subprocess():
    code = ("import sys\n"
            "for i in range(3): sys.stdout.buffer.write(bytes([i]) * (8 * 6 * 3))\n"
            "sys.stdout.buffer.write(b'xx')\n")
    cap = PipeCapture([sys.executable, "-c", code], (8, 6))
    imgs = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        imgs.append(img)
    cap.release()
    assert [int(i[0, 0, 0]) for i in imgs] == [0, 1, 2] and imgs[0].shape == (6, 8, 3)
    missing = PipeCapture(["/nonexistent/gst-launch-1.0"], (8, 6))
    assert not missing.isOpened()


@pytest.mark.hardware
def test_real_v4l2_camera_delivers_frames():
    with open_source("v4l2:/dev/video0") as src:
        f = src.read()
        assert f is not None and f.image.shape[:2] == (src.frame_size[1], src.frame_size[0])


def test_synth_source_plays_a_live_table():
    pytest.importorskip("molt_core.sim.live")
    with open_source("synth:carom?seed=3&shots=1&tier=clean&w=160&h=120&fps=10") as src:
        assert src.finite and src.fps == 10.0 and src.frame_size == (160, 120)
        frames = [src.read() for _ in range(3)]
    assert [f.index for f in frames] == [0, 1, 2] and frames[0].image.shape == (120, 160, 3)
    assert src.read() is None
    endless = open_source("synth:snooker?w=96&h=72")
    assert not endless.finite and endless.read().image.shape == (72, 96, 3)
    endless.close()
    # tier=looks: the live table under the seed's randomised look (the simulator's frames exactly)
    from molt_core.sim.live import LiveTable
    with open_source("synth:blackball?seed=2&tier=looks&w=96&h=72") as looks:
        got = looks.read().image
    want = LiveTable("blackball", 2, tier="looks", frame_size=(96, 72)).next_frame()
    plain = LiveTable("blackball", 2, tier="realistic", frame_size=(96, 72)).next_frame()
    assert np.array_equal(got, want) and np.abs(got.astype(int) - plain).mean() > 5.0
    with pytest.raises(MoltError, match="unknown modality 'pool'"):
        open_source("synth:pool")
    with pytest.raises(MoltError, match="tier 'muddy'"):
        open_source("synth:carom?tier=muddy")
    with pytest.raises(MoltError, match=r"shots=0 out of range"):
        open_source("synth:carom?shots=0")
    with pytest.raises(MoltError, match="style 'busy' not one of calm, club"):
        open_source("synth:carom?style=busy")


def test_synth_source_club_style_is_the_club_session():
    from molt_core.sim import simulate_session
    ses = simulate_session("carom", 2, shots=1, tier="realistic", frame_size=(64, 48), fps=10.0, style="club")
    with open_source("synth:carom?seed=2&shots=1&tier=realistic&w=64&h=48&fps=10&style=club") as src:
        first = [src.read().image for _ in range(5)]
    assert all(np.array_equal(a, b) for a, b in zip(first, ses.frames[:5]))
