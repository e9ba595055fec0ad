"""The shot store: one folder per shot under a state directory, listed through an SQLite index.

Layout under ``root``::

    shots/<id>/shot.json      molt-shot/1 (docs/shot-format.md)
    shots/<id>/shot.x3d       the X3D reconstruction
    shots/<id>/thumbnail.png  top-view picture
    shots/<id>/meta.json      the listing metadata (below), including ``pinned``
    index.sqlite              WAL-mode index of every meta.json (a cache: rebuilt from the folders)
    tmp/                      shots being written or deleted (same file system, so rename is atomic)

A save writes every file into a fresh folder under ``tmp/``, fsyncs the files and the folder,
renames the folder into ``shots/`` and fsyncs ``shots/``: after a power cut a shot is there whole
or not at all. Leftover temporary folders are removed when the store is opened.

An update (``update``: a shot stored before its analysis finished, completed) writes the new
version whole into ``tmp/<id>.next.<pid>.<token>`` first, then moves the old folder to
``tmp/<id>.prev.<pid>.<token>`` and the new one into its place. A power cut leaves the old
version or the new one: opening the store moves a complete ``.next`` folder whose shot is
missing from ``shots/`` into place (and an orphaned ``.prev`` back), before removing leftovers.

Ids name the time: ``YYYYmmdd-HHMMSS-fff`` in UTC, plus ``-N`` when two saves share a millisecond.
Order is not the clock's: each save takes the next insertion number (``seq`` in meta.json), and
"newest", listing and retention follow it, so a box that boots with its clock behind (no RTC
battery, no NTP yet) still lists its newest shot first and drops its oldest. When the clock reads
earlier than the newest stored shot, ``clock_warning()`` says so (in /api/status and the log).

On open the index is reconciled with every folder's meta.json (the truth: it is fsynced, the
index's last commits may be lost in a power cut), ``pinned`` and ``seq`` included.

Metadata keys: ``id``, ``created_at`` (ISO 8601 UTC), ``modality``, ``n_balls``, ``n_potted``,
``pinned``, ``seq`` (insertion number), ``start_frame``, ``end_frame`` (source frame indices),
``duration_s`` (s), ``bytes`` (folder size), ``fps``, ``n_frames``, ``end_reason`` (why the shot
ended: shot.json's), ``cut_at_s`` (only for a shot cut at the store's limit: the limit, s), and
``summary`` (the insights summary, when small).

Thread-safe: the daemon saves from its thread while the HTTP app reads. Files are written outside
the lock, so readers never wait behind an fsync.
"""
from appliance.store.consistency import INDEX_NAME, MAX_LIST_LIMIT
from appliance.store.files import valid_shot_id
from appliance.store.shots import ShotStore, StoreError, StoreFullError

__all__ = ["INDEX_NAME", "MAX_LIST_LIMIT", "ShotStore", "StoreError", "StoreFullError", "valid_shot_id"]
