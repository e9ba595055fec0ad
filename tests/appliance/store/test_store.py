"""The shot store: layout, ids, listing, pins, retention, index rebuilds, thread safety."""
import json
import sqlite3
import threading

import cv2
import numpy as np
import pytest

from appliance.store import ShotStore, StoreFullError, valid_shot_id
from appliance.store.thumbnail import render_thumbnail
from tests.helpers.shotfactory import standard_shot

T0 = 1_700_000_000.0  # 2023-11-14T22:13:20Z


@pytest.fixture(scope="module")
def shots():
    return [standard_shot(k) for k in range(2)]


def _save(store, shots, k, t):
    d, x, p, _ = shots[k % len(shots)]
    return store.save(d, x, p, created_at=t)


def test_layout_and_metadata(tmp_path, shots):
    store = ShotStore(tmp_path)
    d, x, p, _ = shots[0]
    sid = store.save(d, x, p, created_at=T0 + 0.123)
    assert sid == "20231114-221320-123"
    folder = tmp_path / "shots" / sid
    assert sorted(f.name for f in folder.iterdir()) == ["meta.json", "shot.json", "shot.x3d", "thumbnail.png"]
    assert json.loads((folder / "shot.json").read_text()) == json.loads(json.dumps(d))
    assert (folder / "shot.x3d").read_text() == x
    assert (folder / "thumbnail.png").read_bytes() == p
    meta = store.get(sid)
    assert meta["created_at"] == "2023-11-14T22:13:20.123Z"
    assert meta["modality"] == d["modality"]
    assert meta["n_balls"] == len(d["balls"])
    assert meta["pinned"] is False
    assert meta["bytes"] == pytest.approx(sum(f.stat().st_size for f in folder.iterdir()), rel=0.02)
    assert meta["start_frame"] == d.get("start_frame", min(t["frame"] for b in d["balls"] for t in b["track"]))
    assert meta["duration_s"] > 0
    assert json.loads((folder / "meta.json").read_text())["id"] == sid
    assert store.file_path(sid, "shot.x3d") == folder / "shot.x3d"
    assert not list((tmp_path / "tmp").iterdir())
    mode = sqlite3.connect(str(tmp_path / "index.sqlite")).execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"


def test_ids_sort_by_time_with_suffix_on_collision(tmp_path, shots):
    store = ShotStore(tmp_path)
    a = _save(store, shots, 0, T0)
    b = _save(store, shots, 1, T0)
    c = _save(store, shots, 2, T0 + 0.001)
    assert (a, b) == ("20231114-221320-000", "20231114-221320-000-1")
    assert a < b < c and all(valid_shot_id(i) for i in (a, b, c))
    assert [m["id"] for m in store.list()] == [c, b, a]
    assert store.latest()["id"] == c


def test_paging_and_bad_arguments(tmp_path, shots):
    store = ShotStore(tmp_path)
    ids = [_save(store, shots, k, T0 + k) for k in range(5)]
    page1 = store.list(limit=2)
    page2 = store.list(limit=2, before=page1[-1]["id"])
    page3 = store.list(limit=2, before=page2[-1]["id"])
    assert [m["id"] for m in page1 + page2 + page3] == ids[::-1]
    for bad in (0, 501, "3", True):
        with pytest.raises(ValueError, match="limit"):
            store.list(limit=bad)
    with pytest.raises(ValueError, match="before"):
        store.list(before="../etc")
    for bad_id in ("nope", "../../etc/passwd", "/etc/passwd", "20231114-221320-000/../x", ""):
        with pytest.raises(KeyError):
            store.get(bad_id)
    with pytest.raises(KeyError):
        store.get("20991231-235959-999")
    with pytest.raises(ValueError, match="file name"):
        store.file_path(ids[0], "meta.json")
    assert ShotStore(tmp_path / "empty").latest() is None


def test_bad_input_rejected_and_nothing_written(tmp_path, shots):
    store = ShotStore(tmp_path)
    d, x, p, _ = shots[0]
    with pytest.raises(ValueError, match="molt-shot/1"):
        store.save({"schema": "other"}, x, p)
    with pytest.raises(ValueError, match="X3D"):
        store.save(d, "<html/>", p)
    with pytest.raises(ValueError, match="PNG"):
        store.save(d, x, b"GIF89a")
    with pytest.raises(ValueError, match="max_shots"):
        ShotStore(tmp_path, max_shots=0)
    assert store.list() == [] and not list((tmp_path / "shots").iterdir())


def test_pin_survives_reopen_and_index_loss(tmp_path, shots):
    store = ShotStore(tmp_path)
    sid = _save(store, shots, 0, T0)
    assert store.pin(sid, True)["pinned"] is True
    assert store.get(sid)["pinned"] is True
    store.close()
    for suffix in ("", "-wal", "-shm"):
        p = tmp_path / ("index.sqlite" + suffix)
        if p.exists():
            p.unlink()
    store = ShotStore(tmp_path)
    assert store.get(sid)["pinned"] is True
    store.pin(sid, False)
    assert store.list()[0]["pinned"] is False
    with pytest.raises(KeyError):
        store.pin("20991231-235959-999")


def test_delete(tmp_path, shots):
    store = ShotStore(tmp_path)
    a = _save(store, shots, 0, T0)
    b = _save(store, shots, 1, T0 + 1)
    store.pin(a)
    store.delete(a)
    assert [m["id"] for m in store.list()] == [b]
    assert not (tmp_path / "shots" / a).exists()
    with pytest.raises(KeyError):
        store.delete(a)
    with pytest.raises(KeyError):
        store.file_path(a, "shot.json")
    assert store.disk_usage()["shots"] == 1


def test_retention_by_count_keeps_pinned(tmp_path, shots):
    store = ShotStore(tmp_path, max_shots=3)
    ids = [_save(store, shots, k, T0 + k) for k in range(2)]
    store.pin(ids[0])
    ids += [_save(store, shots, k, T0 + k) for k in range(2, 6)]
    kept = [m["id"] for m in store.list()]
    assert kept == [ids[5], ids[4], ids[0]]  # the pinned oldest stays, unpinned oldest go first
    assert sorted(p.name for p in (tmp_path / "shots").iterdir()) == sorted(kept)


def test_retention_by_bytes(tmp_path, shots):
    store = ShotStore(tmp_path)
    one = _save(store, shots, 0, T0)
    size = store.get(one)["bytes"]
    store.close()
    store = ShotStore(tmp_path, max_bytes=int(size * 2.5))
    ids = [one] + [_save(store, shots, 0, T0 + k) for k in range(1, 5)]
    usage = store.disk_usage()
    assert usage["bytes"] <= size * 2.5 and usage["shots"] == 2
    assert [m["id"] for m in store.list()] == [ids[4], ids[3]]


def test_low_disk_drops_oldest_then_refuses(tmp_path, shots, monkeypatch):
    store = ShotStore(tmp_path, min_free_bytes=1_000_000)
    ids = [_save(store, shots, k, T0 + k) for k in range(3)]
    store.pin(ids[2])
    used0 = store.disk_usage()["bytes"]

    # A disk 20 kB above the floor with three shots on it (too little for a fourth, which needs
    # its size plus 16 kB of folder overhead); each shot dropped frees its bytes.
    def free():
        return int(1_000_000 + 20_000 + used0 - store.disk_usage()["bytes"])

    monkeypatch.setattr(store, "_free_bytes", free)
    new = _save(store, shots, 0, T0 + 10)
    remaining = [m["id"] for m in store.list()]
    assert new in remaining and ids[2] in remaining and ids[0] not in remaining
    monkeypatch.setattr(store, "_free_bytes", lambda: 10)
    store.pin(new)
    with pytest.raises(StoreFullError, match="min_free_bytes"):
        _save(store, shots, 0, T0 + 20)
    assert set(m["id"] for m in store.list()) == {ids[2], new}
    assert not list((tmp_path / "tmp").iterdir())


def test_read_miss_rebuilds_from_folders(tmp_path, shots):
    a = ShotStore(tmp_path / "a")
    sid = _save(a, shots, 0, T0)
    b = ShotStore(tmp_path / "b")
    # A folder that appears behind the store's back (restored from a backup, another process).
    import shutil
    shutil.copytree(str(tmp_path / "a" / "shots" / sid), str(tmp_path / "b" / "shots" / sid))
    assert b.list() == []
    assert b.get(sid)["id"] == sid
    assert [m["id"] for m in b.list()] == [sid]
    # A folder removed behind its back disappears from the listing on the next read.
    shutil.rmtree(str(tmp_path / "b" / "shots" / sid))
    with pytest.raises(KeyError):
        b.get(sid)
    assert b.list() == []


def test_meta_json_lost_is_recomputed(tmp_path, shots):
    store = ShotStore(tmp_path)
    sid = _save(store, shots, 1, T0)
    before = store.get(sid)
    store.close()
    (tmp_path / "shots" / sid / "meta.json").write_text("{not json")
    (tmp_path / "index.sqlite").unlink()
    store = ShotStore(tmp_path)
    after = store.get(sid)
    assert after["n_balls"] == before["n_balls"] and after["created_at"] == before["created_at"]
    assert json.loads((tmp_path / "shots" / sid / "meta.json").read_text())["id"] == sid


def test_thread_safety_saves_while_reading(tmp_path, shots):
    store = ShotStore(tmp_path, max_shots=15)
    errors = []
    stop = threading.Event()

    def reader():
        while not stop.is_set():
            try:
                for m in store.list(limit=50):
                    try:
                        store.file_path(m["id"], "shot.json").stat()
                    except (KeyError, FileNotFoundError):
                        pass  # dropped by retention meanwhile: allowed
                store.disk_usage()
            except Exception as exc:  # noqa: BLE001 - any error is a failure here
                errors.append(exc)

    readers = [threading.Thread(target=reader) for _ in range(3)]
    for t in readers:
        t.start()
    saved = []

    def writer(k0):
        for k in range(10):
            saved.append(_save(store, shots, k, T0 + k0 + k))

    writers = [threading.Thread(target=writer, args=(k0,)) for k0 in (0, 100)]
    for t in writers:
        t.start()
    for t in writers:
        t.join()
    stop.set()
    for t in readers:
        t.join()
    assert not errors
    assert len(set(saved)) == 20
    # Listing and retention follow the order of storage (seq), not the ids' times: the two
    # writers' times interleave (T0+k and T0+100+k) however their saves did.
    metas = store.list(limit=100)
    seqs = [m["seq"] for m in metas]
    assert len(metas) == 15 and seqs == list(range(20, 5, -1))
    assert set(m["id"] for m in metas) <= set(saved)


def test_thumbnail_draws_paths(shots):
    d = shots[0][0]
    png = render_thumbnail(d, width_px=200)
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    L, W = d["baize"]["size_mm"]
    assert img.shape[1] == 200 and abs(img.shape[0] / img.shape[1] - W / L) < 0.1
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 3  # more than baize and rail
    with pytest.raises(ValueError, match="width_px"):
        render_thumbnail(d, width_px=10)
    with pytest.raises(ValueError, match="size_mm"):
        render_thumbnail({"balls": []})
