"""livedance's one on-disk cache: derived arrays as ``.npz`` entries (no pickle).

The solved captures of a corpus (:mod:`livedance.corpus.solve`) and the audio features of
training songs (:mod:`livedance.learn.features`) are cached here.  One setting decides where
(docs/faults.md, "The cache"):

* ``LIVEDANCE_CACHE`` unset or empty: ``$HOME/.cache/livedance``;
* ``LIVEDANCE_CACHE=DIR``: that directory;
* ``LIVEDANCE_CACHE=off`` (or ``0``, ``no``, ``none``, ``false``): nothing is cached;
* no usable home (``HOME`` unset or not a directory, as for a service account): nothing is
  cached, and a note says so once.

Entries are named by a key of their source (the SHA-1 of a capture's bytes plus a version tag;
a song's path, size and time stamp) so an edited file or a new solver never reads a stale
entry.  Each member of an entry carries the zip CRC-32: a truncated, bit-flipped or empty entry
fails to load, is reported in one warning naming it, removed, and recomputed by the caller.
"""

from __future__ import annotations

import hashlib
import io
import os
import warnings
from pathlib import Path

import numpy as np

from livedance.errors import LivedanceError, LivedanceWarning, atomic_write_bytes, display_path

#: Values of ``LIVEDANCE_CACHE`` that turn the cache off.
OFF = ("off", "0", "no", "none", "false")

_noted: set[str] = set()


def _note_once(text: str) -> None:
    if text not in _noted:
        _noted.add(text)
        warnings.warn(text, LivedanceWarning, stacklevel=3)


def cache_root() -> Path | None:
    """The cache directory the setting names (not created), or ``None`` when caching is off."""
    env = os.environ.get("LIVEDANCE_CACHE", "").strip()
    if env:
        return None if env.lower() in OFF else Path(env).expanduser()
    home = os.environ.get("HOME", "")
    if not home or not Path(home).is_dir():
        _note_once(f"no home directory (HOME={home or 'unset'}): nothing is cached; set "
                   "LIVEDANCE_CACHE=DIR to cache solved captures and features")
        return None
    return Path(home) / ".cache" / "livedance"


def cache_dir(path: str | os.PathLike | None = None) -> Path | None:
    """``path`` if given, else :func:`cache_root` (``None``: no cache)."""
    return Path(path) if path else cache_root()


def file_key(path: str | os.PathLike, tag: str) -> str:
    """SHA-1 of the file's bytes and ``tag`` (hex, 40 chars)."""
    h = hashlib.sha1(tag.encode("utf-8"))
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def entry_path(directory: Path, key: str, kind: str) -> Path:
    return Path(directory) / f"{kind}-{key}.npz"


def load(directory: Path | None, key: str, kind: str) -> dict[str, np.ndarray] | None:
    """The arrays of entry ``kind-key.npz``, or ``None`` if there is no cache or no entry.

    A damaged entry (truncated, a flipped bit, zero bytes, not a zip) is removed with one
    :class:`~livedance.errors.LivedanceWarning` naming it, and ``None`` returned: the caller
    recomputes it."""
    if directory is None:
        return None
    p = entry_path(directory, key, kind)
    if not p.is_file():
        return None
    try:
        with open(p, "rb") as fh, np.load(fh, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - BadZipFile, zlib.error, OSError, ValueError...
        damaged(p, exc)
        return None


def damaged(path: Path, exc: BaseException | str) -> None:
    """Report a damaged entry once, and remove it so that it is written afresh."""
    reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if isinstance(exc, BaseException) and type(exc).__name__ not in reason:
        reason = f"{type(exc).__name__}: {reason}"
    warnings.warn(f"{display_path(path)}: damaged cache entry ({reason}); recomputing it",
                  LivedanceWarning, stacklevel=3)
    try:
        Path(path).unlink()
    except OSError:
        pass


def save(directory: Path | None, key: str, kind: str, arrays: dict[str, np.ndarray]
         ) -> Path | None:
    """Store arrays as ``kind-key.npz`` atomically; returns the path, ``None`` if there is no
    cache or it is not writable (caching is an optimisation, never an error)."""
    if directory is None:
        return None
    try:
        directory.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        p = entry_path(directory, key, kind)
        atomic_write_bytes(p, buf.getvalue())
        return p
    except (OSError, LivedanceError):
        return None
