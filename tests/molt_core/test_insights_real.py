"""Insights on the real overhead snooker clips through the whole offline pipeline: the keyframes
marked "at collision" and "at pocket" (../shared/realdata/overhead-snooker-clips/keyframes.json)
must be found within 2 frames, by an event of the right kind and balls.

Events can only be as right as the tracks: a keyframe is scored when the tracker followed its
ball there (a ball of its colour within 12 px of the hand-measured pixel in that frame); the
others are counted as tracker misses and reported. A keyframe "at pocket" whose ball is nowhere
near a pocket (null_grad_stoss at the table centre) is not a pot and is left out.
"""
import dataclasses
import json

import numpy as np
import pytest

pytest.importorskip("molt_core.pipeline")
pytest.importorskip("molt_core.detect")
pytest.importorskip("molt_core.molt")

from pathlib import Path  # noqa: E402

from appliance.cmd_track import pipeline_options, track_source  # noqa: E402
from appliance.config import build_modality, load_config  # noqa: E402
from appliance.errors import MoltError  # noqa: E402
from molt_core.geometry import BaizeGeometry  # noqa: E402
from molt_core.insights import analyse_shot  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "data" / "realrig-snooker.toml"
FOLLOW_PX = 12.0
KINDS = {"at collision": "collision", "at pocket": "pot"}


def _tracked(shot, colour, frame, pixel):
    best = None
    for b in shot.balls:
        if b.colour != colour:
            continue
        i = int(np.searchsorted(b.frames, frame))
        if i < len(b.frames) and b.frames[i] == frame:
            d = float(np.linalg.norm(b.xy_px[i] - pixel))
            if best is None or d < best[0]:
                best = (d, b.id)
    return best


@pytest.mark.realdata
def test_real_clip_keyframes_found_within_two_frames(realdata):
    if not CONFIG.is_file():
        pytest.skip(f"{CONFIG} (the real rig's config) is absent")
    folder = realdata / "overhead-snooker-clips"
    clips = json.loads((folder / "keyframes.json").read_text())["clips"]
    cfg = load_config(str(CONFIG))
    modality = build_modality(cfg.game)
    options = dataclasses.replace(pipeline_options(cfg), insights=False)
    scored, found, report = 0, 0, []
    for name, clip in clips.items():
        keys = [k for k in clip["keyframes"] if k["event"] in KINDS]
        if not keys:
            continue
        last = max(k["frame"] for k in clip["keyframes"])
        try:
            shot, _ = track_source(str(folder / clip["video"]), cfg, modality, options, progress=False, max_frames=last + 30)
        except MoltError as exc:
            report.append(f"{name}: not tracked ({exc})")
            continue
        _, events, _ = analyse_shot(shot, modality)
        geom = BaizeGeometry(tuple(map(tuple, np.asarray(shot.corners_px))), shot.size_mm)
        pockets = [(np.array(p.centre_mm) * np.array(shot.size_mm) / (modality.table.length_mm, modality.table.width_mm), p.radius_mm)
                   for p in modality.table.pockets()]
        # One check per collision (every ball of it followed) and per pot.
        groups = {}
        for k in keys:
            groups.setdefault((KINDS[k["event"]], k["frame"] if k["event"] == "at collision" else k["ball"] + str(k["frame"])), []).append(k)
        for (kind, _), ks in groups.items():
            frame = ks[0]["frame"]
            label = f"{name} {kind} of {'+'.join(sorted({k['ball'] for k in ks}))} @{frame}"
            if kind == "pot":
                mm = geom.px_to_mm(np.asarray(ks[0]["pixel"], dtype=np.float64)[None])[0]
                if min(np.linalg.norm(mm - c) - r for c, r in pockets) > 3.0 * 26.0:
                    report.append(f"{label}: not near a pocket, left out")
                    continue
            follows = {k["ball"]: _tracked(shot, k["ball"].lower(), frame, np.asarray(k["pixel"], dtype=np.float64)) for k in ks}
            lost = [c for c, f in follows.items() if f is None or f[0] > FOLLOW_PX]
            if lost:
                report.append(f"{label}: tracker not on {', '.join(lost)}")
                continue
            ids = {f[1] for f in follows.values()}
            hit = [e for e in events if e["type"] == kind and ids <= set(e["balls"]) and abs(e["frame"] - frame) <= 2]
            scored += 1
            found += bool(hit)
            report.append(f"{label}: {'found @' + str(hit[0]['frame']) if hit else 'MISSED'}")
    print("\n".join(report))
    if scored < 3:
        pytest.skip("fewer than three keyframes where the tracker followed the ball:\n" + "\n".join(report))
    assert found == scored, "\n".join(report)
