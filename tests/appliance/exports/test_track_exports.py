"""molt track's exports from a recorded clip: --csv and --picture beside the shot file, and
--overlay: the source video with the tracking drawn, decoded back frame by frame."""
import csv
import json
import xml.etree.ElementTree as ET

import cv2
import numpy as np
import pytest

sim = pytest.importorskip("molt_core.sim")

from appliance.cli import main  # noqa: E402
from appliance.exports.tracks_csv import tracks_csv  # noqa: E402
from molt_core.table import modality_preset  # noqa: E402


@pytest.fixture(scope="module")
def clip_avi(tmp_path_factory):
    clip = sim.simulate_shot(modality_preset("carom"), 2, tier="clean")
    path = tmp_path_factory.mktemp("clip") / "clip.avi"
    h, w = clip.frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (w, h))
    for f in clip.frames:
        vw.write(f)
    vw.release()
    return path, len(clip.frames)


def _decode(path):
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    cap.release()
    return frames


def test_track_writes_csv_picture_and_an_overlay_of_every_frame(tmp_path, clip_avi):
    avi, n_frames = clip_avi
    out, csv_path, svg, mp4 = (tmp_path / n for n in ("shot.json", "tracks.csv", "shot.svg", "overlay.mp4"))
    assert main(["track", str(avi), "--modality", "carom", "--out", str(out), "--csv", str(csv_path),
                 "--picture", str(svg), "--overlay", str(mp4)]) == 0
    record = json.loads(out.read_text())
    assert [b["radius_mm"] for b in record["balls"]] == [28.5, 28.5, 28.5] and record["baize"]["pockets"] == []
    assert csv_path.read_bytes().decode() == tracks_csv(record)
    assert len(list(csv.reader(csv_path.read_text().splitlines()))) == 1 + sum(len(b["track"]) for b in record["balls"])
    assert ET.parse(svg).getroot().tag == "{http://www.w3.org/2000/svg}svg"

    drawn, source = _decode(mp4), _decode(avi)
    assert len(drawn) == len(source) == n_frames
    assert drawn[0].shape == source[0].shape
    # at each ball's tracked place in a mid-shot frame, the ring drawn around it (radius + 2 px)
    # changes the picture there; far from every ball and caption the video is the source's
    k = n_frames // 2
    for b in record["balls"]:
        p = next(s for s in b["track"] if s["frame"] == k)
        x, y, r = int(round(p["x_px"])), int(round(p["y_px"])), int(round(b["radius_px"])) + 2
        ring = [(x + int(round(r * np.cos(a))), y + int(round(r * np.sin(a)))) for a in np.linspace(0, 2 * np.pi, 16)]
        diff = [np.abs(drawn[k][yy, xx].astype(int) - source[k][yy, xx].astype(int)).max() for xx, yy in ring]
        assert np.median(diff) > 40, (b["id"], diff)
    corner = (slice(440, 470), slice(600, 630))
    assert np.abs(drawn[k][corner].astype(int) - source[k][corner].astype(int)).max() < 40


def test_bad_picture_suffix_is_refused_before_tracking(tmp_path, clip_avi, capsys):
    avi, _ = clip_avi
    assert main(["track", str(avi), "--modality", "carom", "--out", str(tmp_path / "s.json"),
                 "--picture", str(tmp_path / "p.jpg")]) == 2
    assert "--picture" in capsys.readouterr().err and not (tmp_path / "s.json").exists()
