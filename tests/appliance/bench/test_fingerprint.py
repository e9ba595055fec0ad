"""The track fingerprint (``molt bench --fingerprint``): a digest that sees one bit of one
position, the same on every run, and shared clips that are absent listed as skipped."""
import hashlib
from pathlib import Path

import numpy as np

from appliance.bench import fingerprint
from appliance.bench.fingerprint import FingerprintClip, ball_digest, run_fingerprint

CLIP = FingerprintClip("own carom clean seed 0", "synth:carom?seed=0&tier=clean&shots=1", "carom")


def test_ball_digest_sees_one_bit_of_one_position():
    frames = np.arange(5, dtype=np.int64)
    xy = np.linspace(10.0, 50.0, 10).reshape(5, 2)
    base = ball_digest("red", frames, xy)
    assert ball_digest("red", frames.copy(), xy.copy()) == base
    nudged = xy.copy()
    nudged[3, 1] = np.nextafter(nudged[3, 1], np.inf)
    assert ball_digest("red", frames, nudged) != base
    assert ball_digest("red", frames + 1, xy) != base
    assert ball_digest("white", frames, xy) != base
    # the documented bytes: the id, then int64 frames, then float64 xy in C order
    h = hashlib.sha1(b"red")
    h.update(frames.astype("<i8").tobytes())
    h.update(xy.astype("<f8").tobytes())
    assert base == h.hexdigest()


def test_a_clip_tracks_to_the_same_digest_twice_and_absent_clips_are_skipped(tmp_path):
    absent = FingerprintClip("independent nowhere", "carom_x/video.avi", "carom", "independent")
    folders = {"independent": tmp_path / "none", "realdata": tmp_path / "none"}
    first = run_fingerprint([CLIP, absent], folders=folders)
    second = run_fingerprint([CLIP], folders=folders)
    row = first["clips"][0]
    assert row["clip"] == CLIP.name and set(row["balls"]) == {"white", "yellow", "red"}
    assert row["digest"] == second["clips"][0]["digest"] and row["balls"] == second["clips"][0]["balls"]
    assert first["clips"][1] == {"clip": "independent nowhere", "skipped": f"{tmp_path / 'none' / 'carom_x/video.avi'} is absent"}
    # the overall digest covers the tracked clips only, in order
    assert first["overall"] == second["overall"] == fingerprint.combined([(CLIP.name, row["digest"])])
    text = fingerprint.render(first)
    assert f"{CLIP.name}: {row['digest']}" in text and "independent nowhere: skipped:" in text
    assert text.splitlines()[-1] == f"overall: {first['overall']}"


def test_the_fixed_set_covers_every_game_and_both_tiers_of_own_renders():
    own = [c for c in fingerprint.CLIPS if c.where is None]
    assert {c.modality for c in own} == {"carom", "blackball", "snooker"}
    assert {t for c in own for t in ("realistic", "hard") if f"tier={t}" in c.source} == {"realistic", "hard"}
    assert len({c.name for c in fingerprint.CLIPS}) == len(fingerprint.CLIPS)
    for c in fingerprint.CLIPS:
        if c.config:
            assert (Path(fingerprint.ROOT) / c.config).is_file(), c.config
