"""The store against its folders: what ``ShotStore`` does on open and whenever the index may
have drifted from the disk (a mixin of ``appliance.store.shots.ShotStore``).

The folders under ``shots/`` are the truth and the SQLite index a cache of their ``meta.json``:
opening finishes or removes what a crash left in ``tmp/``, opens (or rebuilds) the index and
reconciles it with every folder; ``sync`` does the cheap part of that whenever a reader finds a
folder the index does not list, or a listed one gone.
"""
import json
import logging
import os
import shutil
import threading
from pathlib import Path
from typing import Any, Dict, Optional, Set

from appliance.store.files import (
    FILES,
    META,
    finish_cut_updates,
    id_time,
    pid_alive,
    shot_metadata,
    utc_iso,
    valid_shot_id,
)
from appliance.store.index import IndexUnusable, ShotIndex
from molt_core.shot import SCHEMA

log = logging.getLogger(__name__)

INDEX_NAME = "index.sqlite"
MAX_LIST_LIMIT = 500


class StoreConsistency:
    """Opening and reconciling; ``ShotStore`` supplies the state below and ``_replace_meta``."""

    root: Path
    shots_dir: Path
    tmp_dir: Path
    _lock: threading.RLock
    _index: ShotIndex
    _bad: Dict[str, float]

    def _replace_meta(self, folder: Path, meta: Dict[str, Any]) -> None:
        raise NotImplementedError

    def _open_index(self) -> ShotIndex:
        path = self.root / INDEX_NAME
        try:
            return ShotIndex(path)
        except IndexUnusable as exc:
            log.warning("shot index unusable, rebuilding from the folders: %s", exc)
            for suffix in ("", "-wal", "-shm"):
                p = Path(str(path) + suffix)
                if p.exists():
                    p.unlink()
            return ShotIndex(path)

    def _clean_tmp(self) -> None:
        """Remove temporary folders left by a crash (those of live other processes are kept);
        an update cut between its two renames is finished first (see the module docstring)."""
        finish_cut_updates(self.tmp_dir, self.shots_dir)
        for p in self.tmp_dir.iterdir():
            pid = None
            parts = p.name.split(".")
            if len(parts) >= 3 and parts[-2].isdigit():
                pid = int(parts[-2])
            if pid is not None and pid != os.getpid() and pid_alive(pid):
                continue
            log.warning("removing unfinished shot folder %s (left by an interrupted save or delete)", p)
            shutil.rmtree(str(p), ignore_errors=True)

    def _folder_ids(self) -> Set[str]:
        return {p.name for p in self.shots_dir.iterdir() if valid_shot_id(p.name) and p.is_dir()}

    def sync(self, reconcile: bool = False) -> bool:
        """Bring the index in line with the folders; returns True when anything changed.

        reconcile: also compare every indexed row with its folder's meta.json and take the
        folder's (on open: a power cut may have lost the index's last commits, a pin's included)."""
        with self._lock:
            folders = self._folder_ids()
            try:
                indexed = self._index.ids()
            except Exception as exc:  # sqlite3.DatabaseError: the index file broke under us
                log.warning("shot index unreadable (%s); rebuilding", exc)
                self._index.close()
                self._index = self._open_index()
                indexed = set()
            changed = False
            for gone in indexed - folders:
                self._index.remove(gone)
                changed = True
            for new in sorted(folders - indexed):
                meta = self._load_folder(new)
                if meta is not None:
                    self._index.upsert(meta)
                    changed = True
            if reconcile:
                rows = self._index.all_metas()
                for shot_id in sorted(folders & set(rows)):
                    meta = self._read_meta(shot_id)
                    if meta is not None and meta != rows[shot_id]:
                        log.warning("shot %s: the index disagreed with its meta.json (pinned %s -> %s); "
                                    "took the folder's", shot_id, rows[shot_id].get("pinned"), meta.get("pinned"))
                        self._index.upsert(meta)
                        changed = True
            if changed:
                log.info("shot index synchronised with %d folders", len(folders))
            return changed

    def _refresh_partial(self) -> None:
        """Index rows of shots stored partial whose folder holds a newer version (an update cut
        between its rename and the index) take the folder's metadata."""
        for row in self._index.list(MAX_LIST_LIMIT, None):
            if row.get("analysis") != "partial":
                continue
            try:
                meta = json.loads((self.shots_dir / row["id"] / META).read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, ValueError):
                continue
            if isinstance(meta, dict) and meta.get("id") == row["id"] and meta != row:
                self._index.upsert(meta)

    def _read_meta(self, shot_id: str) -> Optional[Dict[str, Any]]:
        """A folder's meta.json when it is readable and names the folder, else None."""
        try:
            meta = json.loads((self.shots_dir / shot_id / META).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError):
            return None
        if not isinstance(meta, dict) or meta.get("id") != shot_id:
            return None
        meta["pinned"] = bool(meta.get("pinned"))
        return meta

    def _load_folder(self, shot_id: str) -> Optional[Dict[str, Any]]:
        """The metadata of a stored folder, or None (logged) when it is incomplete or corrupt."""
        folder = self.shots_dir / shot_id
        try:
            mtime = folder.stat().st_mtime
        except OSError:
            return None
        if self._bad.get(shot_id) == mtime:
            return None
        missing = [n for n in FILES if not (folder / n).is_file()]
        problem = None
        shot_dict = None
        if missing:
            problem = "missing " + ", ".join(missing)
        else:
            try:
                shot_dict = json.loads((folder / "shot.json").read_text(encoding="utf-8"))
                if not isinstance(shot_dict, dict) or shot_dict.get("schema") != SCHEMA:
                    problem = f"shot.json is not a {SCHEMA} object"
            except (OSError, UnicodeDecodeError, ValueError) as exc:
                problem = f"shot.json is unreadable ({exc})"
        if problem is not None:
            log.warning("skipping shot folder %s: %s", folder, problem)
            self._bad[shot_id] = mtime
            return None
        meta = None
        try:
            meta = json.loads((folder / META).read_text(encoding="utf-8"))
            if not isinstance(meta, dict) or meta.get("id") != shot_id:
                meta = None
        except (OSError, UnicodeDecodeError, ValueError):
            meta = None
        if meta is None:
            log.warning("shot folder %s: meta.json missing or corrupt, rebuilt from shot.json", folder)
            meta = dict(shot_metadata(shot_dict), id=shot_id, created_at=utc_iso(id_time(shot_id)),
                        pinned=False)
            meta["bytes"] = self._folder_bytes(folder, extra=len(json.dumps(meta)) + 32)
            try:
                self._replace_meta(folder, meta)
            except OSError as exc:
                log.warning("shot folder %s: cannot rewrite meta.json: %s", folder, exc)
        self._bad.pop(shot_id, None)
        return meta

    @staticmethod
    def _folder_bytes(folder: Path, extra: int = 0) -> int:
        total = extra
        for n in FILES + (META,):
            try:
                total += (folder / n).stat().st_size
            except OSError:
                pass
        return int(total)
