"""The speed section's camera formats and their report (no timing asserted: figures are the bench's)."""
import numpy as np
import pytest

from appliance.bench import report
from appliance.bench.speed import FOURCCS, _camera_frames
from appliance.config import SourceConfig


def frame(seed=0):
    rng = np.random.default_rng(seed)
    img = np.zeros((48, 64, 3), np.uint8)
    img[:] = (40, 120, 30)                                  # baize-like green
    img[10:30, 20:40] = (20, 20, 200)                       # a red square
    return np.clip(img.astype(int) + rng.integers(-1, 2, img.shape), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("fourcc, tol", [("MJPG", 60.0), ("YUYV", 6.0)])
def test_each_format_comes_back_as_the_bgr_frame(fourcc, tol):
    img = frame()
    data, to_bgr = _camera_frames([img], fourcc)
    back = to_bgr(data[0])
    assert back.shape == img.shape and back.dtype == np.uint8
    if fourcc == "YUYV":
        assert data[0].shape == (48, 64, 2)                 # packed 4:2:2, two bytes a pixel
    else:
        assert data[0].ndim == 1 and data[0].size < img.size  # a JPEG byte string
    diff = np.abs(back.astype(int) - img.astype(int))
    assert diff.mean() < 3.0 and np.median(diff) <= 3
    # the red square stays red (chroma kept at the format's resolution)
    assert back[20, 30, 2] > 150 and back[20, 30, 1] < 60
    assert np.percentile(diff, 99) < tol                    # JPEG's 4:2:0 chroma smears colour edges


def test_yuyv_keeps_colour_edges_sharper_than_jpeg():
    img = frame()
    err = {}
    for fourcc in FOURCCS:
        data, to_bgr = _camera_frames([img], fourcc)
        err[fourcc] = np.abs(to_bgr(data[0]).astype(int) - img.astype(int))[8:32, 18:42].max()
    assert err["YUYV"] < err["MJPG"]


def test_unknown_format_is_named():
    with pytest.raises(ValueError, match="fourcc 'H264': not one of MJPG, YUYV"):
        _camera_frames([frame()], "H264")


def test_default_camera_format_is_one_the_bench_measures():
    assert SourceConfig().fourcc in FOURCCS


def test_report_shows_every_format_and_its_target():
    speed = {"core_fps": {"snooker": 1500.0}, "paper_faithful_core_fps": {"snooker": 80.0},
             "speedup": {"snooker": 18.75}, "frame_fps": {"snooker": 700.0}, "clip": {"snooker": "x"},
             "frame_fps_format": "YUYV", "frame_fps_by_format": {"MJPG": {"snooker": 390.0}, "YUYV": {"snooker": 700.0}},
             "frame_path_ms_by_format": {"MJPG": {"snooker": {"decode_ms": 0.8, "motion_ms": 0.5, "track_ms": 1.2}},
                                         "YUYV": {"snooker": {"decode_ms": 0.1, "motion_ms": 0.5, "track_ms": 0.8}}},
             "jit": {"cold_s": 60.0, "warm_s": 5.0, "steady_s": 1.0}}
    text = report.render({"speed": speed})
    assert "frame fps (YUYV)" in text and "YUYV (default)" in text and "MJPG" in text
    assert "cold 60.0 s, warm cache 5.0 s" in text
    t = {x["target"]: x["ok"] for x in report.targets([], [], speed, None)}
    assert t["snooker frame path >= 400 fps (1 thread)"] is True
    assert t["snooker frame path, YUYV (default), >= 400 fps"] is True
    assert t["snooker frame path, MJPG, >= 400 fps"] is False
