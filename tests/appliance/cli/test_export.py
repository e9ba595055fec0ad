"""molt export: the shots from a date on, copied byte for byte with their tracks.csv, skipped when
already backed up, and restored by copying the folders back (the store rebuilds its index)."""
import json
import shutil

import pytest

from appliance.cli import main
from appliance.exports.tracks_csv import tracks_csv
from appliance.store import ShotStore
from tests.helpers.shotfactory import standard_shot

DAY = 86400.0
T0 = 1_798_761_600.0  # 2027-01-01T00:00:00Z


@pytest.fixture()
def store_root(tmp_path):
    d, x, p, _ = standard_shot(0)
    root = tmp_path / "state"
    with ShotStore(root, min_free_bytes=0) as store:
        ids = [store.save(d, x, p, created_at=T0 + k * DAY) for k in range(3)]
        store.pin(ids[0], True)
    return root, ids


def test_export_since_a_date_copies_those_shots_whole(tmp_path, store_root, capsys):
    root, ids = store_root
    dest = tmp_path / "backup"
    assert main(["export", "--state-dir", str(root), "--since", "2027-01-02", "--json", str(dest)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["exported"] == ids[1:] and result["skipped"] == [] and result["gone"] == []
    assert sorted(p.name for p in dest.iterdir()) == ids[1:]
    for sid in ids[1:]:
        for name in ("shot.json", "shot.x3d", "thumbnail.png", "meta.json"):
            assert (dest / sid / name).read_bytes() == (root / "shots" / sid / name).read_bytes()
        record = json.loads((dest / sid / "shot.json").read_text())
        assert (dest / sid / "tracks.csv").read_bytes().decode() == tracks_csv(record)
    # a second run copies nothing again; a run from the start adds the first (pinned) shot
    assert main(["export", "--state-dir", str(root), "--since", "2027-01-02T00:00:00Z", str(dest)]) == 0
    out = capsys.readouterr().out
    assert "exported 0 shots" in out and "(2 already there)" in out
    assert main(["export", "--state-dir", str(root), "--json", str(dest)]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["exported"] == ids[:1] and again["skipped"] == ids[1:]


def test_restore_is_copying_the_folders_back(tmp_path, store_root, capsys):
    root, ids = store_root
    dest = tmp_path / "backup"
    assert main(["export", "--state-dir", str(root), str(dest)]) == 0
    fresh = tmp_path / "fresh"
    (fresh / "shots").mkdir(parents=True)
    for sid in ids:
        shutil.copytree(str(dest / sid), str(fresh / "shots" / sid))
    with ShotStore(fresh, min_free_bytes=0) as store:
        listed = store.list(limit=10)
        assert sorted(m["id"] for m in listed) == ids
        assert store.get(ids[0])["pinned"] is True and store.get(ids[1])["pinned"] is False


@pytest.mark.parametrize("argv, words", [
    (["--since", "yesterday"], ["--since 'yesterday'", "2026-12-01"]),
    (["--state-dir", "/nonexistent/molt"], ["/nonexistent/molt", "no shot store"]),
])
def test_bad_export_arguments_exit_2_naming_them(tmp_path, store_root, capsys, argv, words):
    root, _ = store_root
    args = ["export"] + (argv if "--state-dir" in argv else ["--state-dir", str(root)] + argv) + [str(tmp_path / "b")]
    assert main(args) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, err
