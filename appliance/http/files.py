"""Serving stored shot files: strong ETags, long-lived caching, 304s, and pre-gzipped X3D/JSON.

A stored file never changes under its id, so its ETag comes from the file's identity (path,
size, mtime) and it may be cached for a long time. X3D and JSON are compressed once and kept
in a small LRU, so fifty phones fetching the newest shot cost one gzip, not fifty.
"""
import gzip
import hashlib
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Dict, Optional, Tuple

from starlette.requests import Request
from starlette.responses import Response

CONTENT_TYPES = {"shot.json": "application/json", "shot.x3d": "model/x3d+xml", "thumbnail.png": "image/png"}
COMPRESSIBLE = ("shot.json", "shot.x3d")
CACHE_CONTROL = "public, max-age=31536000, immutable"


class FileCache:
    """LRU of (raw bytes, gzip bytes or None) keyed by ETag; bounded in total bytes. Thread-safe."""

    def __init__(self, max_bytes: int = 32 * 1024 * 1024) -> None:
        self.max_bytes = int(max_bytes)
        self._lock = threading.Lock()
        self._items: "OrderedDict[str, Tuple[bytes, Optional[bytes]]]" = OrderedDict()
        self._etags: Dict[str, str] = {}
        self._size = 0

    def etag_of(self, path: Path) -> Optional[str]:
        """The ETag last computed for ``path`` (stored files never change under their path)."""
        with self._lock:
            return self._etags.get(str(path))

    def remember_etag(self, path: Path, etag: str) -> None:
        with self._lock:
            if len(self._etags) > 4096:
                self._etags.clear()
            self._etags[str(path)] = etag

    def get(self, key: str) -> Optional[Tuple[bytes, Optional[bytes]]]:
        with self._lock:
            item = self._items.get(key)
            if item is not None:
                self._items.move_to_end(key)
            return item

    def put(self, key: str, raw: bytes, gz: Optional[bytes]) -> None:
        size = len(raw) + (len(gz) if gz else 0)
        if size > self.max_bytes // 4:
            return
        with self._lock:
            if key in self._items:
                return
            self._items[key] = (raw, gz)
            self._size += size
            while self._size > self.max_bytes and self._items:
                _, (r, g) = self._items.popitem(last=False)
                self._size -= len(r) + (len(g) if g else 0)


def etag_for(path: Path) -> str:
    st = path.stat()
    ident = f"{path}|{st.st_size}|{st.st_mtime_ns}".encode()
    return '"' + hashlib.sha1(ident).hexdigest()[:20] + '"'


def _matches(if_none_match: str, etags: Tuple[str, ...]) -> bool:
    if if_none_match.strip() == "*":
        return True
    offered = {t.strip()[2:] if t.strip().startswith("W/") else t.strip() for t in if_none_match.split(",")}
    return any(e in offered for e in etags)


def _accepts_gzip(request: Request) -> bool:
    for part in request.headers.get("accept-encoding", "").split(","):
        token, _, params = part.strip().partition(";")
        if token.strip().lower() in ("gzip", "*"):
            return params.replace(" ", "") not in ("q=0", "q=0.0", "q=0.00", "q=0.000")
    return False


def cached_file_response(request: Request, path: Path, name: str, cache: FileCache) -> Optional[Response]:
    """``stored_file_response`` from the caches alone (no disk access), or None when the file's
    bytes are not cached. ``path`` must be a path the store resolved since it last changed."""
    etag = cache.etag_of(path)
    if etag is None:
        return None
    if cache.get(etag) is None:
        return None
    return stored_file_response(request, path, name, cache, etag=etag)


def stored_file_response(request: Request, path: Path, name: str, cache: FileCache,
                         etag: Optional[str] = None) -> Response:
    """The response for one stored file: 304 on a matching If-None-Match, else its bytes
    (gzip-encoded for X3D and JSON when the client accepts it)."""
    if etag is None:
        etag = etag_for(path)
        cache.remember_etag(path, etag)
    etag_gz = etag[:-1] + '-gz"'
    compressible = name in COMPRESSIBLE
    use_gz = compressible and _accepts_gzip(request)
    headers = {"Cache-Control": CACHE_CONTROL, "ETag": etag_gz if use_gz else etag}
    if compressible:
        headers["Vary"] = "Accept-Encoding"
    inm = request.headers.get("if-none-match")
    if inm is not None and _matches(inm, (etag, etag_gz)):
        return Response(status_code=304, headers=headers)
    item = cache.get(etag)
    if item is None:
        raw = path.read_bytes()
        gz = gzip.compress(raw, compresslevel=6, mtime=0) if compressible else None
        cache.put(etag, raw, gz)
    else:
        raw, gz = item
    if use_gz and gz is not None:
        headers["Content-Encoding"] = "gzip"
        body = gz
    else:
        body = raw
    return Response(body, media_type=CONTENT_TYPES[name], headers=headers)


__all__ = ["FileCache", "cached_file_response", "stored_file_response", "etag_for", "CONTENT_TYPES"]
