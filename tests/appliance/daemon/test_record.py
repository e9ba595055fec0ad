"""shot.json as the daemon writes it: molt-shot/1 plus the box's facts, saved with X3D and thumbnail."""
import json

import numpy as np
import pytest

from appliance.store import ShotStore
from appliance.store.record import ShotMeta, save_shot, shot_record
from molt_core.shot import shot_from_dict
from molt_core.table import modality_preset
from tests.helpers.daemon_helpers import FakePipeline, draw, session_script


def _shot():
    script, _ = session_script(shots=1)
    p = FakePipeline(modality_preset("carom"), 20.0, (640, 480))
    p.prepare(draw(script[0]))
    p.start(draw(script[39]), 39)
    for i in range(40, 62):
        p.feed(draw(script[i]), i)
    return p.finish()


def test_record_adds_the_box_facts_to_molt_shot_1():
    shot = _shot()
    rec = shot_record(shot, ShotMeta(40, 60, 1700000000.25, 1700000001.5, "still", "v4l2:/dev/video0", 3, 22))
    assert shot_from_dict(rec).n_frames == shot.n_frames
    assert (rec["start_frame"], rec["end_frame"], rec["end_reason"], rec["source"]) == (40, 60, "still", "v4l2:/dev/video0")
    assert rec["started_at"] == "2023-11-14T22:13:20.250Z" and rec["wall_end"] == 1700000001.5
    assert rec["quality"]["frames_dropped"] == 3 and rec["quality"]["frames_tracked"] == 22
    assert rec["quality"]["confidence"] == 1.0 and rec["quality"]["complete"] is True
    json.dumps(rec)


def test_meta_is_checked():
    with pytest.raises(ValueError, match="end_reason"):
        ShotMeta(1, 2, 0.0, 0.0, "bored")
    with pytest.raises(ValueError, match="before start_frame"):
        ShotMeta(5, 2, 0.0, 0.0)


def test_save_writes_all_three_files(tmp_path):
    store = ShotStore(tmp_path, min_free_bytes=0)
    try:
        sid = save_shot(store, _shot(), modality_preset("carom"), ShotMeta(40, 60, 1700000000.0, 1700000001.0))
        meta = store.get(sid)
        assert (meta["start_frame"], meta["end_frame"]) == (40, 60)
        assert "<X3D" in store.file_path(sid, "shot.x3d").read_text()
        png = store.file_path(sid, "thumbnail.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        import cv2
        img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.shape[1] >= 64
    finally:
        store.close()
