"""``ShotStore``: saving, updating, reading, pinning and deleting shots, and the retention and
free-space limits (the layout and its guarantees: ``appliance.store``). Opening and reconciling
with the folders is ``appliance.store.consistency``'s mixin.
"""
import errno
import json
import logging
import os
import secrets
import shutil
import threading
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Set

from appliance.errors import MoltError
from appliance.store.consistency import MAX_LIST_LIMIT, StoreConsistency
from appliance.store.files import (
    FILES,
    META,
    SHOT_ID_RE,
    fsync_dir,
    id_base,
    shot_blobs,
    shot_metadata,
    utc_iso,
    valid_shot_id,
    write_file_durably,
)

log = logging.getLogger(__name__)

_FOLDER_OVERHEAD_BYTES = 4 * 4096  # directory entries and partial blocks, for the free-space check


class StoreError(MoltError):
    """The store cannot do what was asked (names the path and the cause)."""


class StoreFullError(StoreError):
    """Not enough disk: the shot was not stored, nothing stored before it was harmed."""


class ShotStore(StoreConsistency):
    """Shots on disk, newest first. See the module docstring for the layout and guarantees.

    root: the state directory (created if missing). max_shots, max_bytes: retention limits
    (oldest unpinned shots are dropped past either). min_free_bytes: a save that would leave
    less free disk than this first drops the oldest unpinned shots, then refuses with
    ``StoreFullError``. on_saved: optional callback ``f(meta)`` after each save (for events).
    clock: the wall clock (Unix seconds), for ``created_at`` and ``clock_warning`` (tests set it back).
    """

    def __init__(self, root: Any, max_shots: int = 1000, max_bytes: float = 2e9, min_free_bytes: float = 2e8,
                 on_saved: Optional[Callable[[Dict[str, Any]], None]] = None,
                 clock: Callable[[], float] = time.time) -> None:
        if not isinstance(max_shots, int) or isinstance(max_shots, bool) or max_shots < 1:
            raise ValueError(f"ShotStore: max_shots must be an integer >= 1 (got {max_shots!r})")
        if not (float(max_bytes) >= 1):
            raise ValueError(f"ShotStore: max_bytes must be >= 1 (got {max_bytes!r})")
        if not (float(min_free_bytes) >= 0):
            raise ValueError(f"ShotStore: min_free_bytes must be >= 0 (got {min_free_bytes!r})")
        self.root = Path(root)
        self.max_shots = int(max_shots)
        self.max_bytes = int(max_bytes)
        self.min_free_bytes = int(min_free_bytes)
        self.on_saved = on_saved
        self.clock = clock
        self.shots_dir = self.root / "shots"
        self.tmp_dir = self.root / "tmp"
        self._lock = threading.RLock()
        self._reserved: Set[str] = set()
        self._trash: List[Path] = []  # renamed-away shot folders, removed outside the lock
        self._bad: Dict[str, float] = {}  # folder id -> mtime when found unreadable
        self._last_seq = 0
        self._newest_created: Optional[str] = None
        self._clock_warned = False
        try:
            self.shots_dir.mkdir(parents=True, exist_ok=True)
            self.tmp_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(f"{self.root}: cannot create the shot store: {exc.strerror or exc}") from None
        self._clean_tmp()
        self._index = self._open_index()
        self.sync(reconcile=True)
        self._refresh_partial()
        with self._lock:
            self._last_seq = self._index.max_seq()
            self._newest_created = self._index.newest_created_at()
        self.clock_warning()

    def close(self) -> None:
        with self._lock:
            self._index.close()

    def __enter__(self) -> "ShotStore":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def clock_warning(self, now: Optional[float] = None) -> Optional[str]:
        """A warning when the clock (``now``, default time.time()) reads earlier than the newest
        stored shot, else None; logged once each time it starts."""
        newest = self._newest_created
        now_iso = utc_iso(self.clock() if now is None else float(now))
        if newest is None or now_iso >= newest:
            self._clock_warned = False
            return None
        text = (f"the clock reads {now_iso}, earlier than the newest stored shot ({newest}): no RTC battery "
                f"or NTP yet? Shots stay in the order they were stored")
        if not self._clock_warned:
            self._clock_warned = True
            log.warning("%s", text)
        return text

    # -- saving -----------------------------------------------------------------------------
    def _new_id(self, t: float) -> str:
        base = id_base(t)
        taken = self._reserved
        candidate, n = base, 0
        while candidate in taken or (self.shots_dir / candidate).exists():
            n += 1
            candidate = f"{base}-{n}"
        return candidate

    def _free_bytes(self) -> int:
        return int(shutil.disk_usage(str(self.root)).free)

    def _make_room(self, needed: int) -> None:
        """Drop oldest unpinned shots until ``needed`` bytes fit above min_free_bytes, or refuse."""
        while True:
            free = self._free_bytes()
            if free - needed >= self.min_free_bytes:
                return
            victim = self._index.oldest_unpinned()
            if victim is None:
                raise StoreFullError(
                    f"{self.root}: disk nearly full ({free} bytes free, a shot needs {needed} and "
                    f"store.min_free_bytes is {self.min_free_bytes}) and no unpinned shot is left to drop")
            log.warning("low disk (%d bytes free): dropping oldest unpinned shot %s", free, victim)
            self._delete_locked(victim)

    def _apply_retention(self, keep: str) -> None:
        while True:
            tot = self._index.totals()
            if tot["shots"] <= self.max_shots and tot["bytes"] <= self.max_bytes:
                return
            victim = self._index.oldest_unpinned(exclude=keep)
            if victim is None:
                log.warning("store over its limits (%d shots, %d bytes) but every older shot is pinned",
                            tot["shots"], tot["bytes"])
                return
            self._delete_locked(victim)

    def save(self, shot_dict: Dict[str, Any], x3d_text: str, thumbnail_png: bytes,
             created_at: Optional[float] = None) -> str:
        """Store one shot atomically and return its id.

        shot_dict: a molt-shot/1 dict (checked with ``shot_from_dict``); x3d_text: X3D XML text;
        thumbnail_png: PNG bytes; created_at: Unix time (s) of the shot, default now. Raises
        ValueError for bad input, StoreFullError when the disk is too full, StoreError on other
        I/O failures; in every failure case nothing is left behind.
        """
        blobs = shot_blobs("ShotStore.save", shot_dict, x3d_text, thumbnail_png)
        t = self.clock() if created_at is None else float(created_at)
        self.clock_warning(t)
        with self._lock:
            shot_id = self._new_id(t)
            self._reserved.add(shot_id)
            self._last_seq = seq = max(self._last_seq, self._index.max_seq()) + 1
        try:
            meta = dict(shot_metadata(shot_dict), id=shot_id, created_at=utc_iso(t), pinned=False, seq=seq)
            meta_len = len(json.dumps(meta, sort_keys=True, indent=1)) + 32
            meta["bytes"] = int(sum(len(b) for b in blobs.values()) + meta_len)
            blobs[META] = json.dumps(meta, sort_keys=True, indent=1).encode("utf-8")
            needed = meta["bytes"] + _FOLDER_OVERHEAD_BYTES
            with self._lock:
                self._make_room(needed)
            tmp = self.tmp_dir / f"{shot_id}.{os.getpid()}.{secrets.token_hex(4)}"
            try:
                tmp.mkdir()
                for name in ("shot.json", "shot.x3d", "thumbnail.png", META):
                    write_file_durably(tmp / name, blobs[name])
                fsync_dir(tmp)
            except OSError as exc:
                shutil.rmtree(str(tmp), ignore_errors=True)
                if exc.errno in (errno.ENOSPC, errno.EDQUOT):
                    raise StoreFullError(f"{self.root}: disk full while writing shot {shot_id}; "
                                         f"the shot was not stored ({exc.strerror})") from None
                raise StoreError(f"{tmp}: cannot write shot {shot_id}: {exc.strerror or exc}") from None
            with self._lock:
                try:
                    os.rename(str(tmp), str(self.shots_dir / shot_id))
                    fsync_dir(self.shots_dir)
                except OSError as exc:
                    shutil.rmtree(str(tmp), ignore_errors=True)
                    raise StoreError(f"{self.shots_dir}: cannot move shot {shot_id} in place: "
                                     f"{exc.strerror or exc}") from None
                self._index.upsert(meta)
                if self._newest_created is None or meta["created_at"] > self._newest_created:
                    self._newest_created = meta["created_at"]
                self._apply_retention(keep=shot_id)
        finally:
            with self._lock:
                self._reserved.discard(shot_id)
            self._empty_trash()
        if self.on_saved is not None:
            try:
                self.on_saved(dict(meta))
            except Exception:  # a listener's failure must not fail the save
                log.exception("shot store on_saved callback failed for %s", shot_id)
        return shot_id

    def update(self, shot_id: str, shot_dict: Dict[str, Any], x3d_text: str, thumbnail_png: bytes) -> Dict[str, Any]:
        """Replace a stored shot's files with a new version (same id, creation time and pin),
        atomically (see the module docstring); returns its new metadata. KeyError when the shot
        is unknown (deleted meanwhile), ValueError for bad input, StoreFullError / StoreError as
        ``save``; on failure the stored version is left as it was. Listeners (``on_saved``) hear
        the new metadata."""
        blobs = shot_blobs("ShotStore.update", shot_dict, x3d_text, thumbnail_png)
        old = self.get(shot_id)
        meta = dict(shot_metadata(shot_dict), id=shot_id, created_at=old["created_at"],
                    pinned=bool(old.get("pinned")), seq=old.get("seq"))
        meta_len = len(json.dumps(meta, sort_keys=True, indent=1)) + 32
        meta["bytes"] = int(sum(len(b) for b in blobs.values()) + meta_len)
        blobs[META] = json.dumps(meta, sort_keys=True, indent=1).encode("utf-8")
        token = f"{os.getpid()}.{secrets.token_hex(4)}"
        nxt, prev = self.tmp_dir / f"{shot_id}.next.{token}", self.tmp_dir / f"{shot_id}.prev.{token}"
        try:
            nxt.mkdir()
            for name in ("shot.json", "shot.x3d", "thumbnail.png", META):
                write_file_durably(nxt / name, blobs[name])
            fsync_dir(nxt)
            fsync_dir(self.tmp_dir)
        except OSError as exc:
            shutil.rmtree(str(nxt), ignore_errors=True)
            if exc.errno in (errno.ENOSPC, errno.EDQUOT):
                raise StoreFullError(f"{self.root}: disk full while updating shot {shot_id}; "
                                     f"the stored version is kept ({exc.strerror})") from None
            raise StoreError(f"{nxt}: cannot write shot {shot_id}: {exc.strerror or exc}") from None
        with self._lock:
            home = self.shots_dir / shot_id
            if not home.is_dir():
                shutil.rmtree(str(nxt), ignore_errors=True)
                raise KeyError(shot_id)
            try:
                os.rename(str(home), str(prev))
                os.rename(str(nxt), str(home))
                fsync_dir(self.shots_dir)
                fsync_dir(self.tmp_dir)
            except OSError as exc:
                if not home.exists() and prev.exists():
                    os.rename(str(prev), str(home))
                shutil.rmtree(str(nxt), ignore_errors=True)
                raise StoreError(f"{home}: cannot put the new version of shot {shot_id} in place: "
                                 f"{exc.strerror or exc}") from None
            self._index.upsert(meta)
            self._trash.append(prev)
        self._empty_trash()
        if self.on_saved is not None:
            try:
                self.on_saved(dict(meta))
            except Exception:  # a listener's failure must not fail the update
                log.exception("shot store on_saved callback failed for %s", shot_id)
        return meta

    # -- reading ----------------------------------------------------------------------------
    @property
    def version(self) -> int:
        """Changes whenever the listing may have (a save, delete, pin, rebuild): read it before
        reading the store, and what was read stays valid while it is unchanged."""
        return self._index.version

    def list(self, limit: int = 20, before: Optional[str] = None) -> List[Dict[str, Any]]:
        """Metadata dicts, newest first, at most ``limit`` (1..500); ``before``: an id, for paging."""
        if not isinstance(limit, int) or isinstance(limit, bool) or not (1 <= limit <= MAX_LIST_LIMIT):
            raise ValueError(f"limit must be an integer in 1..{MAX_LIST_LIMIT} (got {limit!r})")
        if before is not None and not valid_shot_id(before):
            raise ValueError(f"before must be a shot id like 20240131-235959-123 (got {before!r})")
        with self._lock:
            return self._index.list(limit, before)

    def latest(self) -> Optional[Dict[str, Any]]:
        """The newest shot's metadata, or None when the store is empty."""
        rows = self.list(limit=1)
        return rows[0] if rows else None

    def get(self, shot_id: str) -> Dict[str, Any]:
        """One shot's metadata; KeyError when the id is unknown or malformed."""
        if not valid_shot_id(shot_id):
            raise KeyError(shot_id)
        with self._lock:
            meta = self._index.get(shot_id)
            folder_there = (self.shots_dir / shot_id).is_dir()
            if meta is not None and not folder_there:
                log.warning("shot %s is indexed but its folder is gone; dropping it from the index", shot_id)
                self._index.remove(shot_id)
                meta = None
            elif meta is None and folder_there and self.sync():
                meta = self._index.get(shot_id)
        if meta is None:
            raise KeyError(shot_id)
        return meta

    def file_path(self, shot_id: str, name: str) -> Path:
        """Path of one stored file (``name`` in shot.json, shot.x3d, thumbnail.png); KeyError if absent."""
        if name not in FILES:
            raise ValueError(f"file name must be one of {', '.join(FILES)} (got {name!r})")
        self.get(shot_id)
        path = self.shots_dir / shot_id / name
        if not path.is_file():
            raise KeyError(shot_id)
        return path

    def disk_usage(self) -> Dict[str, Any]:
        """``shots``, ``pinned``, ``bytes`` (stored), ``free_bytes``, ``total_bytes`` (file system),
        and the limits ``max_shots``, ``max_bytes``, ``min_free_bytes``."""
        with self._lock:
            tot = self._index.totals()
        du = shutil.disk_usage(str(self.root))
        return dict(tot, free_bytes=int(du.free), total_bytes=int(du.total), max_shots=self.max_shots,
                    max_bytes=self.max_bytes, min_free_bytes=self.min_free_bytes)

    # -- changing ---------------------------------------------------------------------------
    def _replace_meta(self, folder: Path, meta: Dict[str, Any]) -> None:
        tmp = folder / (META + ".tmp")
        if tmp.exists():
            tmp.unlink()
        write_file_durably(tmp, json.dumps(meta, sort_keys=True, indent=1).encode("utf-8"))
        os.replace(str(tmp), str(folder / META))
        fsync_dir(folder)

    def pin(self, shot_id: str, pinned: bool = True) -> Dict[str, Any]:
        """Pin (keep past retention) or unpin a shot; returns its new metadata. KeyError if unknown."""
        with self._lock:
            meta = dict(self.get(shot_id), pinned=bool(pinned))
            try:
                self._replace_meta(self.shots_dir / shot_id, meta)
            except OSError as exc:
                raise StoreError(f"{self.shots_dir / shot_id}: cannot update meta.json: {exc.strerror or exc}") from None
            self._index.upsert(meta)
            return meta

    def delete(self, shot_id: str) -> None:
        """Remove a shot (pinned or not). KeyError if unknown."""
        with self._lock:
            self.get(shot_id)
            self._delete_locked(shot_id)
            self._newest_created = self._index.newest_created_at()
        self._empty_trash()

    def _delete_locked(self, shot_id: str) -> None:
        folder = self.shots_dir / shot_id
        # Renaming first makes the removal atomic for readers and for a crash mid-way.
        trash = self.tmp_dir / f"{shot_id}.deleted.{os.getpid()}.{secrets.token_hex(4)}"
        try:
            os.rename(str(folder), str(trash))
            fsync_dir(self.shots_dir)
        except FileNotFoundError:
            trash = None
        except OSError as exc:
            raise StoreError(f"{folder}: cannot delete shot: {exc.strerror or exc}") from None
        self._index.remove(shot_id)
        self._bad.pop(shot_id, None)
        if trash is not None:
            self._trash.append(trash)

    def _empty_trash(self) -> None:
        """Remove deleted folders; called outside the lock so readers never wait for it."""
        with self._lock:
            trash, self._trash = self._trash, []
        for path in trash:
            shutil.rmtree(str(path), ignore_errors=True)


__all__ = ["ShotStore", "StoreError", "StoreFullError", "valid_shot_id", "shot_metadata", "SHOT_ID_RE", "MAX_LIST_LIMIT",
           "FILES", "write_file_durably"]
