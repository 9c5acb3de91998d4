"""Song-level feature extraction for the learning code, with an on-disk cache.

Decoding an mp3 and computing its CSCC/MFCC frames costs about 1.5 s per 3-minute song; training
and cross-validation reuse the same songs many times, so the frames are cached in livedance's
cache (:mod:`livedance.corpus.cache`: ``$LIVEDANCE_CACHE``, default ``~/.cache/livedance``;
``off`` disables it) under ``features/``, one ``.npz`` entry per song and kind, keyed by the
file's absolute path, size, modification time and the extraction parameters.  A damaged entry
is recomputed with one warning naming it.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from livedance.corpus import cache
from livedance.pool import imap as pool_imap

#: Analysis sample rate of every learned model (Hz).
SR = 22050
#: Samples between two CSCC (or MFCC) frames at :data:`SR`: their 10-ms hop, rounded (221).
HOP = int(0.010 * SR + 0.5)
#: CSCC and MFCC frames per second at :data:`SR`: 22050 / 221 = 99.77 (not 100).
FEATURE_FPS = SR / HOP
_VERSION = 2  # 2: .npz entries of the shared cache (were bare .npy files)


def cache_dir() -> Path | None:
    """The feature cache directory (``features/`` of :func:`livedance.corpus.cache.cache_root`),
    or ``None`` when there is no cache (``LIVEDANCE_CACHE=off``, no home directory)."""
    root = cache.cache_root()
    return None if root is None else root / "features"


def _key(path: Path, kind: str, sr: int) -> str:
    st = path.stat()
    raw = f"{path.resolve()}|{st.st_size}|{st.st_mtime_ns}|{kind}|{sr}|{_VERSION}"
    return hashlib.sha1(raw.encode()).hexdigest()[:20]


def compute_features(y: np.ndarray, sr: int, kinds: tuple[str, ...] = ("cscc", "mfcc")
                     ) -> dict[str, np.ndarray]:
    """CSCC ``(n, 36)`` and/or MFCC ``(n, 39)`` float32 frames at :data:`FEATURE_FPS` (99.77
    at :data:`SR`; ``sr / hop`` else) of a mono signal."""
    from livedance.audio.features import CSCC, MFCC

    out = {}
    for k in kinds:
        ext = CSCC(sr) if k == "cscc" else MFCC(sr)
        out[k] = ext.process(y)
    return out


def song_features(path: str | os.PathLike, kinds: tuple[str, ...] = ("cscc", "mfcc"),
                  sr: int = SR, y: np.ndarray | None = None,
                  allow_truncated: bool | None = None) -> dict[str, np.ndarray]:
    """Frames of an audio file per kind (``"cscc"``, ``"mfcc"``), from the cache when present.

    ``y``: the file already decoded at ``sr`` (mono), so a cache miss does not decode it again.
    ``allow_truncated``: a cut file is decoded as far as it goes with a warning (``None``, the
    default, unless strict mode; ``True``) or refused (``False``), as
    :func:`~livedance.audio.io.load_audio`.
    """
    from livedance.audio.io import load_audio
    from livedance.errors import check_readable_file

    p = check_readable_file(path)
    cdir = cache_dir()
    out: dict[str, np.ndarray] = {}
    missing = []
    for k in kinds:
        z = cache.load(cdir, _key(p, k, sr), k) if cdir is not None else None
        if z is not None:
            X = z.get("frames")
            if X is not None and X.ndim == 2 and X.dtype == np.float32:
                out[k] = X
                continue
            cache.damaged(cache.entry_path(cdir, _key(p, k, sr), k), "unexpected contents")
        missing.append(k)
    if missing:
        if y is None:
            y, _ = load_audio(p, sr=sr, allow_truncated=allow_truncated)
        new = compute_features(y, sr, tuple(missing))
        for k, X in new.items():
            out[k] = X
            if cdir is not None:
                cache.save(cdir, _key(p, k, sr), k, {"frames": X})
    return out


def _worker(args):
    path, kinds, sr, allow_truncated = args
    return song_features(path, kinds, sr, allow_truncated=allow_truncated)


def many_song_features(paths: list[Path], kinds: tuple[str, ...] = ("cscc", "mfcc"),
                       sr: int = SR, n_jobs: int = 2, progress=None,
                       allow_truncated: bool | None = None) -> list[dict[str, np.ndarray]]:
    """:func:`song_features` of many files, ``n_jobs`` processes; ``progress(i)`` per file done."""
    jobs = [(str(p), kinds, sr, allow_truncated) for p in paths]
    results = map(_worker, jobs) if n_jobs <= 1 or len(jobs) <= 1 else \
        pool_imap(_worker, jobs, n_jobs)  # Ctrl-C stops the workers quietly
    res = []
    for r in results:
        res.append(r)
        if progress:
            progress(1)
    return res


def model_fps(pool: int) -> float:
    """Measure frames per second of CSCC frames pooled by ``pool``: ``FEATURE_FPS / pool``
    (19.955 for 5).  Measure frame ``k`` is CSCC frames ``[k*pool, (k+1)*pool)``: the music at
    song time ``t`` s is measure frame ``t * model_fps(pool)``, in training and live alike."""
    return FEATURE_FPS / int(pool)


def pool_frames(X: np.ndarray, k: int) -> np.ndarray:
    """Average non-overlapping blocks of ``k`` frames: ``(n, d) → (ceil(n/k), d)``."""
    if k <= 1:
        return np.asarray(X, dtype=np.float64)
    n, d = X.shape
    m = -(-n // k)
    pad = m * k - n
    Xp = np.concatenate([X, np.repeat(X[-1:], pad, axis=0)]) if pad and n else X
    return Xp.reshape(m, k, d).mean(axis=1, dtype=np.float64)


def standardise(X: np.ndarray) -> np.ndarray:
    """Per-song z-scoring of every column (removes loudness and recording differences)."""
    mu = X.mean(axis=0)
    sd = X.std(axis=0)
    return (X - mu) / np.where(sd > 1e-8, sd, 1.0)
