"""Insights on the real overhead snooker clips through the whole offline pipeline: every keyframe
marked "at collision", "at pocket" or "in pocket" (../shared/realdata/overhead-snooker-clips/
keyframes.json) must be found within 2 frames by an event of the right kind and balls.

Keyframe frame numbers are corrected per clip exactly as tests/appliance/bench/test_realclips.py does
(tests/data/realclip-frame-offsets.json: one clip's keyframes were measured on a longer cut of its
recording). "The right balls": for each colour, the tracked ball of that colour nearest to the
first keyframe of that colour (the choice test_realclips makes). Every such keyframe is checked,
whether or not the tracker followed the ball there (how far the track was from the keyframe is
reported); the ones missed today are listed below as strict xfails with the reason.

One keyframe is not a pot: null_grad_stoss's red "at pocket" @122 lies at the table centre, 400 mm
from the nearest pocket, where the footage shows the red arriving and staying until the clip's last
frame (167). There the check is the opposite: no pot of the red at all.
"""
import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from tests.helpers.known_misses import case

pytest.importorskip("molt_core.pipeline")
pytest.importorskip("molt_core.detect")
pytest.importorskip("molt_core.tracker")

from appliance.config import build_modality, load_config  # noqa: E402
from appliance.errors import MoltError  # noqa: E402
from appliance.offline import pipeline_options, track_source  # noqa: E402
from molt_core.geometry import BaizeGeometry  # noqa: E402

TESTS = Path(__file__).resolve().parents[2]
CONFIG = TESTS / "data" / "realrig-snooker.toml"
WITHIN_FRAMES = 2
KINDS = {"at collision": "collision", "at pocket": "pot", "in pocket": "pot"}


def _realclip_helpers():
    """tests/appliance/bench/test_realclips.py's keyframe helpers (one frame correction for all tests)."""
    spec = importlib.util.spec_from_file_location("_realclip_helpers", TESTS / "appliance" / "bench" / "test_realclips.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


corrected_keyframes = _realclip_helpers().corrected_keyframes

# Every check: (clip, kind, balls, corrected frame). Pinned so that a change in keyframes.json or
# in the frame offsets shows here.
CHECKS = (
    ("video_1_0233_0240", "collision", "RED+WHITE", 29),
    ("video_1_0233_0240", "pot", "RED", 62),
    ("video_12_0205_0208", "collision", "RED+WHITE", 25),
    ("simulation_vs_reality_1_0008_0011", "collision", "RED+WHITE", 30),
    ("simulation_vs_reality_1_0008_0011", "pot", "RED", 32),
    ("simulation_vs_reality_1_0049_0053", "collision", "RED+WHITE", 39),
    ("null_grad_stoss_1_0003_0009", "collision", "RED+WHITE", 33),
    ("null_grad_stoss_1_0003_0009", "not a pot", "RED", 122),
)

# Checks missed today. A miss that starts passing fails the run (strict xfail): take it off.
# (video_1's pot came off once the rig config set its pockets where the holes are:
# tests/data/realrig-snooker.toml's *_pocket_setback_mm; found at 63 against 62.)
KNOWN_MISSES = {}


def _label(check) -> str:
    clip, kind, balls, frame = check
    return f"{clip}-{kind.replace(' ', '-')}-{balls}@{frame}"


def _checks_from_keyframes(clips: dict) -> list:
    out = []
    for name, clip in clips.items():
        keys = [k for k in corrected_keyframes(name, clip) if k["event"] in KINDS]
        collisions = {}
        for k in keys:
            if KINDS[k["event"]] == "collision":
                collisions.setdefault(k["frame"], set()).add(k["ball"])
        for frame, balls in collisions.items():
            out.append((name, "collision", "+".join(sorted(balls)), frame))
        for k in keys:
            if KINDS[k["event"]] == "pot":
                out.append((name, "pot", k["ball"], k["frame"]))
    return out


_SHOTS = {}


def _analysed(realdata, name):
    """(shot, events, keyframes) of one clip, tracked once per test session."""
    if name not in _SHOTS:
        folder = realdata / "overhead-snooker-clips"
        clip = json.loads((folder / "keyframes.json").read_text())["clips"][name]
        cfg = load_config(str(CONFIG))
        modality = build_modality(cfg.game)
        options = dataclasses.replace(pipeline_options(cfg), insights=True)
        keys = corrected_keyframes(name, clip)
        last = max(k["frame"] for k in keys)
        try:
            shot, _ = track_source(str(folder / clip["video"]), cfg, modality, options, progress=False,
                                   max_frames=last + 30)
        except MoltError as exc:
            _SHOTS[name] = exc
        else:
            # the pipeline's own analysis (molt_core.insights.analyse_shot), as molt track runs it
            _SHOTS[name] = (shot, shot.extra["events"], keys, modality)
    got = _SHOTS[name]
    if isinstance(got, Exception):
        pytest.fail(f"{name}: not tracked ({got})")
    return got


def _position(ball, frame):
    i = int(np.searchsorted(ball.frames, frame))
    if i < len(ball.frames) and ball.frames[i] == frame:
        return ball.xy_px[i]
    return None


def _chosen_ball(shot, keys, colour):
    """The tracked ball of this colour nearest to the colour's first keyframe, and its distance."""
    first = next(k for k in keys if k["ball"] == colour)
    truth = np.asarray(first["pixel"], dtype=np.float64)
    cands = [(float(np.linalg.norm(p - truth)), b.id) for b in shot.balls if b.colour == colour.lower()
             for p in [_position(b, first["frame"])] if p is not None]
    return min(cands)[1] if cands else None


def _params():
    return [case(check, (check,), KNOWN_MISSES, _label(check)) for check in CHECKS]


@pytest.mark.realdata
def test_checks_cover_every_collision_and_pocket_keyframe(realdata):
    clips = json.loads((realdata / "overhead-snooker-clips" / "keyframes.json").read_text())["clips"]
    expected = sorted(_checks_from_keyframes(clips))
    pinned = sorted((c[0], "pot" if c[1] == "not a pot" else c[1], c[2], c[3]) for c in CHECKS)
    assert pinned == expected


@pytest.mark.realdata
@pytest.mark.parametrize("check", _params())
def test_real_clip_keyframe_found_within_two_frames(realdata, check):
    if not CONFIG.is_file():
        pytest.skip(f"{CONFIG} (the real rig's config) is absent")
    name, kind, balls, frame = check
    shot, events, keys, modality = _analysed(realdata, name)
    colours = balls.split("+")
    ids = {c: _chosen_ball(shot, keys, c) for c in colours}
    assert None not in ids.values(), f"no tracked ball of colour {[c for c, i in ids.items() if i is None]}"
    # How far each track is from the keyframe pixel at the keyframe (for the report).
    at = {}
    for c in colours:
        k = next(k for k in keys if k["ball"] == c and k["frame"] == frame)
        p = _position(shot.ball(ids[c]), frame)
        at[c] = None if p is None else round(float(np.linalg.norm(p - np.asarray(k["pixel"], float))), 1)
    listing = "; ".join(f"{e['type']}@{e['frame']} {'+'.join(e['balls'])}" for e in events if e["type"] != "rest")
    if kind == "not a pot":
        pots = [e for e in events if e["type"] == "pot" and ids[colours[0]] in e["balls"]]
        # The red stays on the cloth at the keyframe pixel to the end of the clip.
        k = next(k for k in keys if k["ball"] == colours[0] and k["frame"] == frame)
        geom = BaizeGeometry(tuple(map(tuple, np.asarray(shot.corners_px))), shot.size_mm)
        mm = geom.px_to_mm(np.asarray(k["pixel"], dtype=np.float64)[None])[0]
        pockets = [np.array(p.centre_mm) * np.array(shot.size_mm) / (modality.table.length_mm, modality.table.width_mm)
                   for p in modality.table.pockets()]
        assert min(np.linalg.norm(mm - c) for c in pockets) > 300.0
        assert not pots, f"a pot of the red reported although it stays on the table: {listing}"
        assert not shot.ball(ids[colours[0]]).potted.any(), "the shot sinks the red although it stays on the table"
        return
    want = set(ids.values())
    hit = [e for e in events if e["type"] == kind and want <= set(e["balls"]) and abs(e["frame"] - frame) <= WITHIN_FRAMES]
    assert hit, (f"no {kind} of {sorted(want)} within {WITHIN_FRAMES} frames of {frame} "
                 f"(tracks at the keyframe: {at} px off); events: {listing}")
    print(f"{_label(check)}: {kind} @{hit[0]['frame']} (tracks at the keyframe: {at} px off)")
    if kind == "pot":
        # the shot itself (its states, hence the replay) sinks the ball there too
        sunk = shot.ball(ids[colours[0]]).potted_frame()
        assert sunk is not None and abs(sunk - frame) <= WITHIN_FRAMES, f"the shot marks it potted at {sunk}"


CLIPS_WITH_KEYFRAMES = ("video_1_0233_0240", "video_12_0205_0208", "simulation_vs_reality_1_0008_0011",
                        "simulation_vs_reality_1_0049_0053", "gleitreibungskoeffizient_0000_0005",
                        "null_grad_stoss_1_0003_0009")


@pytest.mark.realdata
@pytest.mark.parametrize("name", CLIPS_WITH_KEYFRAMES)
def test_real_clip_events_only_for_the_balls_on_the_table(realdata, name):
    """None invented: every strike, collision, cushion and pot is of the balls the keyframes name
    (the clips show only those: a white and a red, or the white alone). On video_1 and
    gleitreibung the player's sleeve, hand or arm over a cushion is detected as a black or pink
    ball on the median still and moves off with the arm; nothing set it moving, so it makes no
    events."""
    if not CONFIG.is_file():
        pytest.skip(f"{CONFIG} (the real rig's config) is absent")
    shot, events, keys, _ = _analysed(realdata, name)
    real = {_chosen_ball(shot, keys, c) for c in {k["ball"] for k in keys}} - {None}
    invented = [f"{e['type']}@{e['frame']} {'+'.join(e['balls'])}" for e in events
                if e["type"] != "rest" and not set(e["balls"]) <= real]
    assert not invented, f"events of balls not on the table (tracked: {[b.id for b in shot.balls]}): {invented}"


# The balls on the table in each clip, by eye on its frames (the keyframes name the same ones).
ON_TABLE = {"video_1_0233_0240": ("red", "white"), "video_12_0205_0208": ("red", "white"),
            "simulation_vs_reality_1_0008_0011": ("red", "white"),
            "simulation_vs_reality_1_0049_0053": ("red", "white"),
            "gleitreibungskoeffizient_0000_0005": ("white",), "null_grad_stoss_1_0003_0009": ("red", "white")}
_HELD = ("since a still ball nothing touched is held while something covers its place (h-detect; independent "
         "blackball hard shot02: a red under an arm was put on the arm and dragged 75 px), the phantom made of "
         "the arm or hand on the median still is held at its first place, uncertain, and never sets off: it "
         "makes no events, but nothing in its motion shows it is not a ball")
NOT_FLAGGED = {
    "video_1_0233_0240": _HELD, "video_12_0205_0208": _HELD, "gleitreibungskoeffizient_0000_0005": _HELD,
    "simulation_vs_reality_1_0008_0011": (
        "the bridge hand, read as a pink on the median still, rests on the cloth through the clip's last "
        "frame: its track never moves, so nothing in the motion shows it is not a ball"),
    "null_grad_stoss_1_0003_0009": (
        "since the baize is the noses' feet on the bed plane (h-baize; 7-13 px inside the seen noses on this rig) "
        "the hand's pink track is held at its first place (1154, 372) px for the whole clip instead of following "
        "the hand, and the top-right pocket's hole is read as a black ball (1853, 34) mm: the rig's pocket "
        "setbacks (tests/data/realrig-snooker.toml) were measured through the seen noses' quadrilateral and "
        "want measuring again in bed-plane mm"),
}


@pytest.mark.realdata
@pytest.mark.parametrize("name", [case(n, (n,), NOT_FLAGGED, n) for n in CLIPS_WITH_KEYFRAMES])
def test_real_clip_tracks_that_are_not_its_balls_make_no_events(realdata, name):
    """Every track that is none of the clip's balls (video_1: the bridge hand as a pink and the
    sleeve as a black; gleitreibung: the arm as a black; null_grad_stoss: the hand as a pink)
    sets off with nothing to move it, and the summary names it under unexplained_motion (so its
    motion makes no events); none of the clip's own balls is named there."""
    if not CONFIG.is_file():
        pytest.skip(f"{CONFIG} (the real rig's config) is absent")
    shot, _, keys, _ = _analysed(realdata, name)
    real = {_chosen_ball(shot, keys, c) for c in {k["ball"] for k in keys}} - {None}
    assert sorted(shot.ball(b).colour for b in real) == sorted(ON_TABLE[name])
    flagged = set(shot.extra["summary"]["unexplained_motion"])
    others = {b.id for b in shot.balls} - real
    assert flagged == others, f"flagged {sorted(flagged)}, tracks that are not the clip's balls {sorted(others)}"


@pytest.mark.realdata
def test_a_rolling_ball_on_real_cloth_decelerates_as_rolling_resistance_says(realdata):
    """gleitreibungskoeffizient (the thesis' friction run): the white, struck along the table,
    rolls to rest. Its speed from the insights falls in a straight line while it rolls (R^2 >=
    0.99), at 0.05-0.2 m/s^2: a rolling resistance of 0.005-0.02 g, what billiard cloth shows
    (the fit here reads 0.0975 m/s^2, 0.0099 g). This checks the rig's millimetres, the clip's
    frame rate and the speed estimates together on real footage."""
    if not CONFIG.is_file():
        pytest.skip(f"{CONFIG} (the real rig's config) is absent")
    folder = realdata / "overhead-snooker-clips"
    cfg = load_config(str(CONFIG))
    shot, _ = track_source(str(folder / "gleitreibungskoeffizient_0000_0005.mp4"), cfg, build_modality(cfg.game),
                           pipeline_options(cfg), progress=False)
    speeds = np.array(shot.extra["summary"]["balls"]["white"]["speed_m_s"], dtype=np.float64)
    peak = int(np.argmax(speeds[:, 1]))
    # rolling: from 4 frames after the strike (the slide is over) to 0.03 m/s (about to stop)
    roll = speeds[(speeds[:, 0] >= speeds[peak, 0] + 4) & (speeds[:, 1] > 0.03)]
    t = roll[:, 0] / shot.fps
    slope, icpt = np.polyfit(t, roll[:, 1], 1)
    resid = roll[:, 1] - (slope * t + icpt)
    r2 = 1.0 - float(np.sum(resid ** 2) / np.sum((roll[:, 1] - roll[:, 1].mean()) ** 2))
    assert len(roll) >= 40 and r2 >= 0.99, (len(roll), r2)
    assert 0.05 <= -slope <= 0.2, f"deceleration {-slope:.4f} m/s^2"
