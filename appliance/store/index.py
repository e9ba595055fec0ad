"""The shot store's SQLite index: one row of metadata per stored shot, for fast listing.

The folders under ``shots/`` are the truth; this index is a cache of their ``meta.json`` that
can be thrown away and rebuilt at any time (``ShotStore`` does so when the two disagree). The
database runs in WAL mode so readers (the HTTP API) never wait behind the writer (the daemon).

One ``ShotIndex`` owns one connection; the caller serialises access with its own lock.
"""
import itertools
import json
import logging
import sqlite3
from pathlib import Path
from typing import Any, Dict, List, Optional, Set

log = logging.getLogger(__name__)

# 2: the ``seq`` column (insertion order: listing and retention follow it, not the clock).
SCHEMA_VERSION = 2

_DDL = """
CREATE TABLE IF NOT EXISTS shots (
    id TEXT PRIMARY KEY,
    created_at TEXT NOT NULL,
    modality TEXT,
    n_balls INTEGER NOT NULL,
    n_potted INTEGER NOT NULL,
    pinned INTEGER NOT NULL DEFAULT 0,
    start_frame INTEGER,
    end_frame INTEGER,
    duration_s REAL,
    bytes INTEGER NOT NULL,
    seq INTEGER NOT NULL DEFAULT 0,
    meta TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS shots_seq ON shots(seq, id);
CREATE TABLE IF NOT EXISTS info (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""


# Every change of any index gets a new number (never reused, even by a rebuilt index), so a
# reader can cache what it built from the index until ``version`` moves.
_VERSIONS = itertools.count(1)


class IndexUnusable(Exception):
    """The index file cannot be opened or read as an index; the store deletes and rebuilds it."""


class ShotIndex:
    """SQLite index of shot metadata at ``path`` (WAL mode).

    Rows hold the metadata dict (``meta.json``) of each shot: ``id`` (sortable by time),
    ``created_at`` (ISO 8601 UTC), ``modality``, ``n_balls``, ``n_potted``, ``pinned`` (bool),
    ``start_frame``, ``end_frame``, ``duration_s`` (seconds), ``bytes`` (folder size), ``seq``
    (the store's insertion number; 0 for shots stored before it existed, which then follow their
    ids). Newest and oldest are by (seq, id), never by the wall clock.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.version = next(_VERSIONS)
        try:
            self._db = sqlite3.connect(str(self.path), timeout=5.0, isolation_level=None,
                                       check_same_thread=False)
            self._db.execute("PRAGMA journal_mode=WAL")
            # NORMAL in WAL mode is durable against application crashes; a power cut may lose the
            # last index rows, which the folders restore on the next open.
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(_DDL)
            row = self._db.execute("SELECT value FROM info WHERE key='schema'").fetchone()
            if row is None:
                self._db.execute("INSERT INTO info(key, value) VALUES('schema', ?)", (str(SCHEMA_VERSION),))
            elif row[0] != str(SCHEMA_VERSION):
                raise IndexUnusable(f"{self.path}: index schema {row[0]}, expected {SCHEMA_VERSION}")
        except sqlite3.DatabaseError as exc:
            self.close()
            raise IndexUnusable(f"{self.path}: {exc}") from None

    def close(self) -> None:
        db = getattr(self, "_db", None)
        if db is not None:
            try:
                db.close()
            except sqlite3.Error:  # pragma: no cover - closing a broken file
                pass
            self._db = None

    # -- writes ---------------------------------------------------------------------------
    def upsert(self, meta: Dict[str, Any]) -> None:
        """Insert or replace one shot's row from its metadata dict."""
        self.version = next(_VERSIONS)
        self._db.execute(
            "INSERT OR REPLACE INTO shots(id, created_at, modality, n_balls, n_potted, pinned, start_frame, "
            "end_frame, duration_s, bytes, seq, meta) VALUES(?,?,?,?,?,?,?,?,?,?,?,?)",
            (meta["id"], meta["created_at"], meta.get("modality"), int(meta.get("n_balls", 0)),
             int(meta.get("n_potted", 0)), 1 if meta.get("pinned") else 0, meta.get("start_frame"),
             meta.get("end_frame"), meta.get("duration_s"), int(meta.get("bytes", 0)), int(meta.get("seq") or 0),
             json.dumps(meta, sort_keys=True)))

    def remove(self, shot_id: str) -> None:
        self.version = next(_VERSIONS)
        self._db.execute("DELETE FROM shots WHERE id=?", (shot_id,))

    # -- reads ----------------------------------------------------------------------------
    @staticmethod
    def _row_meta(row: Any) -> Dict[str, Any]:
        meta = json.loads(row[0])
        meta["pinned"] = bool(row[1])
        return meta

    def ids(self) -> Set[str]:
        return {r[0] for r in self._db.execute("SELECT id FROM shots")}

    def get(self, shot_id: str) -> Optional[Dict[str, Any]]:
        row = self._db.execute("SELECT meta, pinned FROM shots WHERE id=?", (shot_id,)).fetchone()
        return None if row is None else self._row_meta(row)

    def all_metas(self) -> Dict[str, Dict[str, Any]]:
        """Every row's metadata by id (for the store's reconciliation with the folders)."""
        return {r[0]: self._row_meta(r[1:]) for r in self._db.execute("SELECT id, meta, pinned FROM shots")}

    def list(self, limit: int, before: Optional[str] = None) -> List[Dict[str, Any]]:
        """Newest first (by seq, then id); ``before`` keeps the shots stored before it (for
        paging; an id no longer indexed pages by id)."""
        if before is None:
            rows = self._db.execute("SELECT meta, pinned FROM shots ORDER BY seq DESC, id DESC LIMIT ?", (limit,))
        else:
            at = self._db.execute("SELECT seq FROM shots WHERE id=?", (before,)).fetchone()
            if at is None:
                rows = self._db.execute("SELECT meta, pinned FROM shots WHERE id < ? ORDER BY seq DESC, id DESC "
                                        "LIMIT ?", (before, limit))
            else:
                rows = self._db.execute("SELECT meta, pinned FROM shots WHERE seq < ? OR (seq = ? AND id < ?) "
                                        "ORDER BY seq DESC, id DESC LIMIT ?", (at[0], at[0], before, limit))
        return [self._row_meta(r) for r in rows]

    def oldest_unpinned(self, exclude: Optional[str] = None) -> Optional[str]:
        row = self._db.execute("SELECT id FROM shots WHERE pinned=0 AND id != ? ORDER BY seq ASC, id ASC LIMIT 1",
                               (exclude or "",)).fetchone()
        return None if row is None else row[0]

    def max_seq(self) -> int:
        return int(self._db.execute("SELECT COALESCE(MAX(seq), 0) FROM shots").fetchone()[0])

    def newest_created_at(self) -> Optional[str]:
        """The latest ``created_at`` (ISO 8601 UTC strings sort as times), or None."""
        return self._db.execute("SELECT MAX(created_at) FROM shots").fetchone()[0]

    def totals(self) -> Dict[str, int]:
        """``shots``, ``bytes`` and ``pinned`` over the whole index."""
        n, b, p = self._db.execute("SELECT COUNT(*), COALESCE(SUM(bytes), 0), COALESCE(SUM(pinned), 0) "
                                   "FROM shots").fetchone()
        return {"shots": int(n), "bytes": int(b), "pinned": int(p)}


__all__ = ["ShotIndex", "IndexUnusable", "SCHEMA_VERSION"]
