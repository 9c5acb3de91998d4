"""A content-keyed cache of derived arrays (``.npz`` without pickle).

Entries live in :func:`cache_dir` (``$LIVEDANCE_CACHE``, else ``~/.cache/livedance``) and are
named by the SHA-1 of the source file's bytes plus a version tag, so an edited file or a new
solver never reads a stale entry.  A corrupt or unreadable entry is ignored and recomputed.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path

import numpy as np

from livedance.errors import atomic_write_bytes


def cache_dir(path: str | os.PathLike | None = None) -> Path:
    """The cache directory (created on demand)."""
    d = Path(path) if path else Path(os.environ.get("LIVEDANCE_CACHE",
                                                     Path.home() / ".cache" / "livedance"))
    return d


def file_key(path: str | os.PathLike, tag: str) -> str:
    """SHA-1 of the file's bytes and ``tag`` (hex, 40 chars)."""
    h = hashlib.sha1(tag.encode("utf-8"))
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load(directory: Path, key: str, kind: str) -> dict[str, np.ndarray] | None:
    """The arrays of entry ``kind-key.npz``, or ``None`` if absent or unreadable."""
    p = directory / f"{kind}-{key}.npz"
    if not p.is_file():
        return None
    try:
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError):
        return None


def save(directory: Path, key: str, kind: str, arrays: dict[str, np.ndarray]) -> Path | None:
    """Store arrays as ``kind-key.npz`` atomically; returns the path, ``None`` if the cache is
    not writable (caching is an optimisation, never an error)."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        p = directory / f"{kind}-{key}.npz"
        atomic_write_bytes(p, buf.getvalue())
        return p
    except OSError:
        return None
