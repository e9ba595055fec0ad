"""Injected faults: a full disk mid-write, kill -9 mid-save, a lost or broken index, a corrupt shot."""
import errno
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import appliance.store.shots as store_mod  # save() looks write_file_durably up there
from appliance.store import ShotStore, StoreFullError
from tests.helpers.shotfactory import standard_shot

T0 = 1_700_000_000.0
ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def shot():
    return standard_shot(0)


def _complete(folder: Path) -> bool:
    names = sorted(p.name for p in folder.iterdir())
    return names == ["meta.json", "shot.json", "shot.x3d", "thumbnail.png"]


def test_enospc_mid_write_leaves_nothing(tmp_path, shot, monkeypatch):
    store = ShotStore(tmp_path)
    d, x, p, _ = shot
    kept = store.save(d, x, p, created_at=T0)
    real = store_mod.write_file_durably
    calls = []

    def failing(path, data):
        calls.append(path.name)
        if len(calls) == 2:  # the first file is written, the second finds the disk full
            real(path, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, data)

    monkeypatch.setattr(store_mod, "write_file_durably", failing)
    with pytest.raises(StoreFullError, match="disk full"):
        store.save(d, x, p, created_at=T0 + 1)
    assert calls[:2] == ["shot.json", "shot.x3d"]
    assert [m["id"] for m in store.list()] == [kept]
    assert sorted(q.name for q in (tmp_path / "shots").iterdir()) == [kept]
    assert not list((tmp_path / "tmp").iterdir())
    # The store keeps working once the disk has room again.
    monkeypatch.setattr(store_mod, "write_file_durably", real)
    again = store.save(d, x, p, created_at=T0 + 2)
    assert [m["id"] for m in store.list()] == [again, kept]


def test_other_io_error_is_a_store_error(tmp_path, shot, monkeypatch):
    store = ShotStore(tmp_path)
    d, x, p, _ = shot

    def failing(path, data):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(store_mod, "write_file_durably", failing)
    with pytest.raises(store_mod.StoreError, match="Input/output error"):
        store.save(d, x, p)
    assert store.list() == [] and not list((tmp_path / "tmp").iterdir())


_CHILD = r"""
import json, os, sys, time
from pathlib import Path
import appliance.store.shots as store_mod  # save() looks write_file_durably up there
from appliance.store import ShotStore
root, marker, src = sys.argv[1], sys.argv[2], Path(sys.argv[3])
d = json.loads((src / "shot.json").read_text())
x = (src / "shot.x3d").read_text()
p = (src / "thumbnail.png").read_bytes()
store = ShotStore(root)
store.save(d, x, p, created_at={t0!r})
real = store_mod.write_file_durably
def slow(path, data):
    real(path, data)
    if path.name == "shot.x3d":
        open(marker, "w").write(str(path))
        time.sleep(60)
store_mod.write_file_durably = slow
store.save(d, x, p, created_at={t0!r} + 1)
"""


def test_kill_9_mid_save_leaves_whole_shots_only(tmp_path, shot):
    root = tmp_path / "state"
    marker = tmp_path / "in-write"
    code = _CHILD.format(t0=T0)
    src = tmp_path / "input"
    src.mkdir()
    d, x, p, _ = shot
    (src / "shot.json").write_text(json.dumps(d))
    (src / "shot.x3d").write_text(x)
    (src / "thumbnail.png").write_bytes(p)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    child = subprocess.Popen([sys.executable, "-c", code, str(root), str(marker), str(src)], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not marker.exists():
            assert child.poll() is None, child.stderr.read().decode()
            assert time.monotonic() < deadline, "child never reached the middle of its save"
            time.sleep(0.05)
        partial = Path(marker.read_text()).parent
        assert partial.parent == root / "tmp" and partial.is_dir()
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        child.stdout.close()
        child.stderr.close()
    assert child.returncode == -signal.SIGKILL
    store = ShotStore(root)  # the reboot: the half-written folder is cleaned away
    listed = store.list()
    assert [m["id"] for m in listed] == ["20231114-221320-000"]
    assert not partial.exists() and not list((root / "tmp").iterdir())
    for folder in (root / "shots").iterdir():
        assert _complete(folder)
        json.loads((folder / "shot.json").read_text())
    d, x, p, _ = shot
    assert store.save(d, x, p, created_at=T0 + 1) == "20231114-221321-000"


def test_deleted_index_is_rebuilt(tmp_path, shot):
    store = ShotStore(tmp_path)
    d, x, p, _ = shot
    ids = [store.save(d, x, p, created_at=T0 + k) for k in range(3)]
    store.pin(ids[1])
    store.close()
    for suffix in ("", "-wal", "-shm"):
        f = tmp_path / ("index.sqlite" + suffix)
        if f.exists():
            f.unlink()
    store = ShotStore(tmp_path)
    listed = store.list()
    assert [m["id"] for m in listed] == ids[::-1]
    assert [m["pinned"] for m in listed] == [False, True, False]


def test_garbage_index_file_is_replaced(tmp_path, shot, caplog):
    store = ShotStore(tmp_path)
    d, x, p, _ = shot
    sid = store.save(d, x, p, created_at=T0)
    store.close()
    for suffix in ("-wal", "-shm"):
        f = tmp_path / ("index.sqlite" + suffix)
        if f.exists():
            f.unlink()
    (tmp_path / "index.sqlite").write_bytes(b"this is not an sqlite database" * 100)
    with caplog.at_level(logging.WARNING, logger="appliance.store"):
        store = ShotStore(tmp_path)
    assert [m["id"] for m in store.list()] == [sid]
    assert any("index unusable" in r.getMessage() for r in caplog.records)


def test_corrupt_shot_json_is_skipped_with_a_log_line(tmp_path, shot, caplog):
    store = ShotStore(tmp_path)
    d, x, p, _ = shot
    good = store.save(d, x, p, created_at=T0)
    bad = store.save(d, x, p, created_at=T0 + 1)
    store.close()
    (tmp_path / "shots" / bad / "shot.json").write_text('{"schema": "molt-shot/1", "balls": [')
    (tmp_path / "index.sqlite").unlink()
    with caplog.at_level(logging.WARNING, logger="appliance.store"):
        store = ShotStore(tmp_path)
    assert [m["id"] for m in store.list()] == [good]
    lines = [r.getMessage() for r in caplog.records if bad in r.getMessage()]
    assert lines and "shot.json" in lines[0]
    with pytest.raises(KeyError):
        store.get(bad)
    # Saving and listing go on around it.
    new = store.save(d, x, p, created_at=T0 + 2)
    assert [m["id"] for m in store.list()] == [new, good]


def test_folder_missing_a_file_is_skipped(tmp_path, shot, caplog):
    store = ShotStore(tmp_path)
    d, x, p, _ = shot
    sid = store.save(d, x, p, created_at=T0)
    store.close()
    (tmp_path / "shots" / sid / "shot.x3d").unlink()
    (tmp_path / "index.sqlite").unlink()
    with caplog.at_level(logging.WARNING, logger="appliance.store"):
        store = ShotStore(tmp_path)
    assert store.list() == []
    assert any("missing shot.x3d" in r.getMessage() for r in caplog.records)


def _index_files(root: Path):
    return [root / ("index.sqlite" + s) for s in ("", "-wal", "-shm")]


def test_a_pin_survives_an_index_rolled_back_by_a_power_cut(tmp_path, shot, capsys):
    """meta.json is fsynced, the index's last commit may not be (WAL, synchronous=NORMAL): an
    index rolled back to before a pin must not unpin the shot, nor let retention drop it."""
    d, x, p, _ = shot
    store = ShotStore(tmp_path, max_shots=3)
    ids = [store.save(d, x, p, created_at=T0 + k) for k in range(3)]
    store.close()
    saved = {f.name: f.read_bytes() for f in _index_files(tmp_path) if f.exists()}
    store = ShotStore(tmp_path, max_shots=3)
    store.pin(ids[0])                                  # the oldest: retention's first choice
    store.close()
    for f in _index_files(tmp_path):                   # the power cut: the pin's commit is lost
        if f.exists():
            f.unlink()
    for name, data in saved.items():
        (tmp_path / name).write_bytes(data)
    assert json.loads((tmp_path / "shots" / ids[0] / "meta.json").read_text())["pinned"] is True
    store = ShotStore(tmp_path, max_shots=3)
    assert store.get(ids[0])["pinned"] is True
    assert store.disk_usage()["pinned"] == 1
    new = store.save(d, x, p, created_at=T0 + 10)      # over max_shots: the oldest unpinned goes
    kept = [m["id"] for m in store.list()]
    with capsys.disabled():
        print(f"\n[probe] pinned shot after a rolled-back index: pinned={store.get(ids[0])['pinned']}, "
              f"kept after retention={ids[0] in kept}")
    assert kept == [new, ids[2], ids[0]]
    store.close()


def test_a_clock_set_back_a_day_keeps_the_order_of_storage(tmp_path, shot, caplog):
    from types import SimpleNamespace

    from appliance.config import MoltConfig
    from appliance.http.api import status_dict
    from appliance.state import Status
    d, x, p, _ = shot
    store = ShotStore(tmp_path, max_shots=4)
    before = [store.save(d, x, p, created_at=T0 + k) for k in range(3)]
    assert store.clock_warning(now=T0 + 10) is None
    day_back = T0 - 86400.0
    with caplog.at_level(logging.WARNING, logger="appliance.store"):
        after = [store.save(d, x, p, created_at=day_back + k) for k in range(2)]
    assert any("earlier than the newest stored shot" in r.getMessage() for r in caplog.records)
    # Newest is the last stored, whatever its clock said; retention dropped the first stored.
    assert store.latest()["id"] == after[-1]
    assert [m["id"] for m in store.list()] == after[::-1] + before[:0:-1]
    assert [m["id"] for m in store.list(limit=2, before=after[0])] == [before[2], before[1]]
    warning = store.clock_warning(now=day_back + 5)
    assert warning and "earlier than the newest stored shot" in warning
    # Reopened (the index rebuilt from the folders keeps the order: seq is in meta.json).
    store.close()
    for f in _index_files(tmp_path):
        if f.exists():
            f.unlink()
    store = ShotStore(tmp_path, max_shots=4, clock=lambda: day_back + 5)
    assert [m["id"] for m in store.list()] == after[::-1] + before[:0:-1]
    svc = SimpleNamespace(store=store, status=Status(), config=MoltConfig())
    assert "earlier than the newest stored shot" in (status_dict(svc)["clock_warning"] or "")
    store.close()
