"""The real overhead snooker clips (../shared/realdata/overhead-snooker-clips, 1280x720 @ 30 fps):
every hand-measured keyframe (start, collisions, pocket entry, rest) must be matched by the
right ball, of the right colour, within 4 px. The rig's config is tests/data/realrig-snooker.toml.

"The right ball": for each colour the ball chosen is the tracked ball of that colour nearest to
the first keyframe of that colour, and every later keyframe of that colour must be matched by
the same ball.

Keyframe frame numbers are corrected per clip by tests/data/realclip-frame-offsets.json (one
clip's keyframes were measured on a longer cut of its recording); the correction is checked from
the footage alone, without the tracker, by ``test_keyframe_times_match_the_footage``.
"""
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from tests.helpers.known_misses import case

pytest.importorskip("molt_core.detect")
pytest.importorskip("molt_core.tracker")

from appliance.config import build_modality, load_config  # noqa: E402
from appliance.errors import MoltError  # noqa: E402
from appliance.offline import pipeline_options, track_source  # noqa: E402

CONFIG = Path(__file__).resolve().parents[2] / "data" / "realrig-snooker.toml"
OFFSETS = Path(__file__).resolve().parents[2] / "data" / "realclip-frame-offsets.json"
TOLERANCE_PX = 4.0


def frame_offsets() -> dict:
    """Clip name -> frames to add to its keyframes' frame numbers (0 for clips not listed)."""
    return {n: int(v["offset"]) for n, v in json.loads(OFFSETS.read_text())["offsets"].items()}


def corrected_keyframes(name: str, clip: dict) -> list:
    """The clip's keyframes with frame numbers in this clip's own decoded frames."""
    off = frame_offsets().get(name, 0)
    return [dict(k, frame=k["frame"] + off) for k in clip["keyframes"]]


def _position(ball, frame):
    i = int(np.searchsorted(ball.frames, frame))
    if i < len(ball.frames) and ball.frames[i] == frame:
        return ball.xy_px[i]
    return None


def keyframe_rows(clip_dir: Path, name: str, clip: dict):
    """Track one clip up to its last keyframe; one row per keyframe."""
    cfg = load_config(str(CONFIG))
    modality = build_modality(cfg.game)
    options = dataclasses.replace(pipeline_options(cfg), insights=False)
    keyframes = corrected_keyframes(name, clip)
    last = max(k["frame"] for k in keyframes)
    rows = []
    try:
        shot, _ = track_source(str(clip_dir / clip["video"]), cfg, modality, options, progress=False, max_frames=last + 1)
        REPEATED[name] = list(shot.extra["quality"]["repeated_frames"])
    except MoltError as exc:
        return [dict(clip=name, ball=k["ball"], event=k["event"], frame=k["frame"], truth=tuple(k["pixel"]),
                     pred=None, pred_px=None, error_px=None, ok=False, note=str(exc)) for k in keyframes]
    chosen = {}
    for k in keyframes:
        colour = k["ball"].lower()
        truth = np.asarray(k["pixel"], dtype=np.float64)
        if colour not in chosen:
            cands = [(float(np.linalg.norm(p - truth)), b.id) for b in shot.balls if b.colour == colour
                     for p in [_position(b, k["frame"])] if p is not None]
            chosen[colour] = min(cands)[1] if cands else None
        bid = chosen[colour]
        p = _position(shot.ball(bid), k["frame"]) if bid is not None else None
        err = None if p is None else float(np.linalg.norm(p - truth))
        # Colours right: no ball of another colour is nearer to the keyframe than the chosen one.
        others = [float(np.linalg.norm(q - truth)) for b in shot.balls if b.colour != colour
                  for q in [_position(b, k["frame"])] if q is not None]
        colour_ok = err is not None and (not others or min(others) > err)
        rows.append(dict(clip=name, ball=k["ball"], event=k["event"], frame=k["frame"], truth=tuple(k["pixel"]),
                         pred=bid, pred_px=None if p is None else (round(float(p[0]), 1), round(float(p[1]), 1)),
                         error_px=err, ok=bool(err is not None and err <= TOLERANCE_PX and colour_ok),
                         note="" if colour_ok else "another colour is nearer"))
    return rows


def format_rows(rows) -> str:
    out = [f"{'clip':<36} {'ball':<6} {'event':<13} {'frame':>5} {'truth px':>12} {'tracked':>8} {'at px':>16} {'err px':>7}  ok"]
    for r in rows:
        err = "-" if r["error_px"] is None else f"{r['error_px']:.2f}"
        out.append(f"{r['clip']:<36} {r['ball']:<6} {r['event']:<13} {r['frame']:>5} {str(r['truth']):>12} "
                   f"{str(r['pred']):>8} {str(r['pred_px']):>16} {err:>7}  {'yes' if r['ok'] else 'NO'} {r['note']}")
    return "\n".join(out)


def _clips(realdata):
    d = realdata / "overhead-snooker-clips"
    data = json.loads((d / "keyframes.json").read_text())
    return d, {n: c for n, c in data["clips"].items() if c["keyframes"]}


CLIP_NAMES = ("video_1_0233_0240", "video_12_0205_0208", "simulation_vs_reality_1_0008_0011",
              "simulation_vs_reality_1_0049_0053", "gleitreibungskoeffizient_0000_0005", "null_grad_stoss_1_0003_0009")
KEYFRAMES_PER_CLIP = {"video_1_0233_0240": 6, "video_12_0205_0208": 6, "simulation_vs_reality_1_0008_0011": 6,
                      "simulation_vs_reality_1_0049_0053": 5, "gleitreibungskoeffizient_0000_0005": 2,
                      "null_grad_stoss_1_0003_0009": 6}

# Keyframes missed today, each checked by eye on the frame (8x crops with both positions and the
# 31 px ball outline drawn) and, for the still ones, against a silhouette fit
# (molt_core.detect.refine.refine_centres) on that frame. A miss that starts passing fails the run
# (strict xfail): take it off this list.
GT_OFF_BALL = ("ground truth: the keyframe lies off the ball on the frame (white at rest: video_1 @93 6.9 px "
               "above the 31 px white disc, gleitreibung @104 9.6 px above it, over the ball's shadow); the "
               "track fits the disc")
TRACKER_STREAK_MID = ("frame time: the white, struck at ~37 px/frame (30 fps), stops dead on the red: frame 31 shows "
                      "it at rest at y 530, the contact point the keyframe gives for frame 30; frame 30's exposure "
                      "shows a streak whose centre runs y ~494-525 and the red not yet moving (the contact falls "
                      "between the exposures); the track reports the exposure's middle, y 508, as the shot "
                      "format's frame times say, 22-23 px before the contact")
TRACKER_POT_STREAK = ("frame time: the red, sent at ~30 px/frame into the side pocket below, is a streak at frame 32 "
                      "whose centre runs from y ~640 to ~667 over the exposure, its end over the pocket's black; "
                      "the keyframe (y 669) marks where it enters, the track the exposure's middle (y 652)")
KNOWN_MISSES = {
    ("video_1_0233_0240", 5): GT_OFF_BALL,
    ("simulation_vs_reality_1_0008_0011", 1): TRACKER_STREAK_MID,
    ("simulation_vs_reality_1_0008_0011", 2): TRACKER_STREAK_MID,
    ("simulation_vs_reality_1_0008_0011", 5): TRACKER_POT_STREAK,
    ("gleitreibungskoeffizient_0000_0005", 1): GT_OFF_BALL,
}


_CACHE = {}
REPEATED = {}   # clip -> quality.repeated_frames of its keyframe track


def _rows_for(realdata, name):
    if name not in _CACHE:
        d, clips = _clips(realdata)
        _CACHE[name] = keyframe_rows(d, name, clips[name])
    return _CACHE[name]


def _params():
    return [case((name, i), (name, i), KNOWN_MISSES, f"{name}-{i}")
            for name in CLIP_NAMES for i in range(KEYFRAMES_PER_CLIP[name])]


@pytest.mark.realdata
@pytest.mark.parametrize("name,i", _params())
def test_real_clip_keyframe_matched_within_4px(realdata, name, i):
    rows = _rows_for(realdata, name)
    if i == 0:
        print("\n" + format_rows(rows))
    row = rows[i]
    assert row["ok"], "keyframe missed:\n" + format_rows([row])


@pytest.mark.realdata
@pytest.mark.parametrize("name", CLIP_NAMES)
def test_repeated_pictures_are_the_frames_that_repeat(realdata, name):
    """video_1 and video_12_0205 are a 15 fps camera in a 30 fps file (every picture twice),
    the others a 30 fps camera. The track names as repeated exactly the frames whose decoded
    picture is the one before again (mean |difference| under 0.05 grey; distinct pictures of
    these clips differ by 0.2 and more), from frame 2 on (frame 1 is always tracked: the
    tracker learns there whether the source is noisy)."""
    import cv2
    _rows_for(realdata, name)
    assert name in REPEATED, f"{name}: not tracked"
    folder, clips = _clips(realdata)
    last = max(k["frame"] for k in corrected_keyframes(name, clips[name]))
    cap = cv2.VideoCapture(str(folder / clips[name]["video"]))
    same, prev = [], None
    try:
        for i in range(last + 1):
            ok, im = cap.read()
            assert ok, f"{name}: frame {i} not decoded"
            if prev is not None and i >= 2 and float(cv2.absdiff(im, prev).mean()) < 0.05:
                same.append(i)
            prev = im
    finally:
        cap.release()
    assert REPEATED[name] == same
    halves = {"video_1_0233_0240", "video_12_0205_0208"}
    assert (len(same) >= (last - 2) // 2) if name in halves else not same, (name, len(same), last)


@pytest.mark.realdata
def test_every_clip_with_keyframes_is_covered(realdata):
    _, clips = _clips(realdata)
    assert sorted(clips) == sorted(CLIP_NAMES)
    assert {n: len(c["keyframes"]) for n, c in clips.items()} == KEYFRAMES_PER_CLIP


def _grey_patches(path: Path, x: int, y: int, half: int = 12) -> np.ndarray:
    """(N, 2 half + 1, 2 half + 1) float32 grey patches centred on pixel (x, y), every frame."""
    import cv2
    cap = cv2.VideoCapture(str(path))
    out = []
    try:
        while True:
            ok, im = cap.read()
            if not ok:
                break
            out.append(cv2.cvtColor(im[y - half:y + half + 1, x - half:x + half + 1], cv2.COLOR_BGR2GRAY))
    finally:
        cap.release()
    return np.asarray(out, np.float32)


@pytest.mark.realdata
def test_keyframe_times_match_the_footage(realdata):
    """The keyframes' frame numbers, as corrected, agree with the footage, read without the
    tracker: the red ball at rest is hit at its "at collision" keyframe, so its patch (25 x 25
    px at the keyframe pixel) first changes (mean absolute difference from frame 0 over 8 grey
    levels; a still red stays under 4) one frame later, give or take one."""
    folder, clips = _clips(realdata)
    offsets = frame_offsets()
    assert set(offsets) <= set(clips), "offsets name clips that have no keyframes"
    checked = []
    for name, clip in clips.items():
        hits = [k for k in corrected_keyframes(name, clip) if k["ball"] == "RED" and k["event"] == "at collision"]
        if not hits:
            continue
        k = hits[0]
        patches = _grey_patches(folder / clip["video"], *k["pixel"])
        change = np.abs(patches - patches[0]).mean(axis=(1, 2))
        moved = np.flatnonzero(change > 8.0)
        assert len(moved), f"{name}: the red at {k['pixel']} never moves"
        first = int(moved[0])
        checked.append(name)
        assert abs(first - (k["frame"] + 1)) <= 1, (
            f"{name}: the red's patch first changes at frame {first}, the corrected keyframe says {k['frame']}")
    assert len(checked) >= 5 and set(offsets) <= set(checked)
