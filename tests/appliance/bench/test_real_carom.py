"""Real carom footage out of a match broadcast (../shared/realdata/carom-broadcast-frames: 37
consecutive 1920x1080 frames, TV overlays round the table) through ``molt track`` with the match
table's config (tests/data/carom-match.toml). The cut starts mid-shot: the white and the yellow
are already rolling, so the median of the first frames (where detection looks when the shot
starts from rest) smears them out; the pipeline detects on the first frame instead, and on the
second to tell which balls are rolling and how fast (the tracker starts those unlocked, moving).
Checked by eye on the frames: the white rolls down-left, the yellow rolls down-right into the
right cushion around frame 17 and comes back, the red stays where it is."""
import json
from pathlib import Path

import numpy as np
import pytest

from appliance.cli import main

CONFIG = Path(__file__).resolve().parents[2] / "data" / "carom-match.toml"
FIRST = 5  # the yellow's first frames, checked against detection alone


@pytest.fixture(scope="module")
def shot(realdata, tmp_path_factory):
    out = tmp_path_factory.mktemp("carom") / "shot.json"
    rc = main(["track", str(realdata / "carom-broadcast-frames"), "--modality", "carom", "--config", str(CONFIG),
               "--out", str(out)])
    assert rc == 0
    return json.loads(out.read_text())


def _xy(ball):
    return np.array([[p["x_px"], p["y_px"]] for p in ball["track"]])


@pytest.mark.realdata
def test_every_ball_of_a_cut_in_shot_is_found_and_followed(shot):
    balls = {b["colour"]: b for b in shot["balls"]}
    assert sorted(balls) == ["red", "white", "yellow"] and shot["n_frames"] == 37
    white, yellow, red = _xy(balls["white"]), _xy(balls["yellow"]), _xy(balls["red"])
    assert len(white) == len(yellow) == len(red) == 37
    # the white rolls down-left the whole cut, a few px every frame
    step = np.diff(white, axis=0)
    assert np.all(step[:, 0] < -2.0) and np.all(step[:, 1] > 2.0)
    # the yellow rolls down-right into the right cushion and back: its contact point on the
    # baize reaches one radius from the cushion line (the baize's right side, x = the table's
    # length in table mm: the geometry maps the bed plane, where the noses' feet are) and then
    # moves left. 9 mm: 4 px at this camera's 0.45 px/mm.
    length_mm = float(shot["baize"]["size_mm"][0])
    r_mm = 61.5 / 2.0
    k = int(np.argmax(yellow[:, 0]))
    x_mm = float(balls["yellow"]["track"][k]["x_mm"])
    assert 14 <= k <= 20 and abs(length_mm - r_mm - x_mm) < 9.0, (k, x_mm)
    assert np.all(np.diff(yellow[:k + 1, 0]) > 0) and np.all(np.diff(yellow[k:, 0]) < 0)
    assert np.all(np.diff(yellow[:, 1]) > 0)
    # the red never moves
    assert np.max(np.linalg.norm(red - red[0], axis=1)) < 1.0


@pytest.mark.realdata
def test_the_yellows_cushion_is_an_event(shot):
    cushions = [(e["frame"], e.get("cushion")) for e in shot["events"] if e["type"] == "cushion"
                and e["balls"] == ["yellow"]]
    assert len(cushions) == 1 and cushions[0][1] == "right" and 14 <= cushions[0][0] <= 20, shot["events"]
    assert not [e for e in shot["events"] if "red" in e["balls"]]


@pytest.mark.realdata
def test_a_ball_rolling_at_the_cut_is_followed_from_its_first_frames(shot, realdata):
    """Frames 1-4 of the yellow and the white within 1 px of where detection alone finds them on
    each frame. Before the reset was told which balls roll, it took the yellow (not the cue ball,
    which is always searched for widely) for still: held at frame 1, 13 px behind, frames 2-4
    filled in a line, 6-9 px behind. Now the yellow is 0.04-0.23 px off, the white 0.02-0.19."""
    import cv2

    from appliance.config import build_modality, load_config
    from molt_core.baize import find_baize
    from molt_core.detect import detect_balls
    modality = build_modality(load_config(str(CONFIG)).game)
    files = sorted((realdata / "carom-broadcast-frames").glob("*.jpg"))[:FIRST]
    tracks = {b["colour"]: _xy(b) for b in shot["balls"]}
    geom = None
    for i, f in enumerate(files[1:], start=1):
        frame = cv2.imread(str(f))
        geom = geom or find_baize(frame, (modality.table.length_mm, modality.table.width_mm),
                                  modality.camera.px_per_mm(frame.shape[1]))
        dets = detect_balls(frame, geom, modality)
        for colour in ("yellow", "white"):
            d = next(d for d in dets if d.colour == colour)
            xy = tracks[colour][i]
            assert np.hypot(d.x_px - xy[0], d.y_px - xy[1]) <= 1.0, (colour, i, (d.x_px, d.y_px), xy)
