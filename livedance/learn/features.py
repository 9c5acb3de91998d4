"""Song-level feature extraction for the learning code, with an on-disk cache.

Decoding an mp3 and computing its CSCC/MFCC frames costs about 1.5 s per 3-minute song; training
and cross-validation reuse the same songs many times, so the frames are cached as ``.npy`` files
(no pickle) under ``$LIVEDANCE_CACHE/features`` (default ``~/.cache/livedance/features``),
keyed by the file's absolute path, size, modification time and the extraction parameters.
"""

from __future__ import annotations

import hashlib
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

#: Analysis sample rate of every learned model (Hz).
SR = 22050
_VERSION = 1


def cache_dir() -> Path | None:
    """The feature cache directory, or ``None`` when ``LIVEDANCE_CACHE=off``."""
    env = os.environ.get("LIVEDANCE_CACHE")
    if env and env.lower() in ("off", "0", "none"):
        return None
    d = (Path(env) if env else Path.home() / ".cache" / "livedance") / "features"
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return d if os.access(d, os.W_OK) else None


def _key(path: Path, kind: str, sr: int) -> str:
    st = path.stat()
    raw = f"{path.resolve()}|{st.st_size}|{st.st_mtime_ns}|{kind}|{sr}|{_VERSION}"
    return hashlib.sha1(raw.encode()).hexdigest()[:20]


def compute_features(y: np.ndarray, sr: int, kinds: tuple[str, ...] = ("cscc", "mfcc")
                     ) -> dict[str, np.ndarray]:
    """CSCC ``(n, 36)`` and/or MFCC ``(n, 39)`` float32 frames at 100 fps of a mono signal."""
    from livedance.audio.features import CSCC, MFCC

    out = {}
    for k in kinds:
        ext = CSCC(sr) if k == "cscc" else MFCC(sr)
        out[k] = ext.process(y)
    return out


def song_features(path: str | os.PathLike, kinds: tuple[str, ...] = ("cscc", "mfcc"),
                  sr: int = SR, y: np.ndarray | None = None,
                  allow_truncated: bool = False) -> dict[str, np.ndarray]:
    """Frames of an audio file per kind (``"cscc"``, ``"mfcc"``), from the cache when present.

    ``y``: the file already decoded at ``sr`` (mono), so a cache miss does not decode it again.
    ``allow_truncated``: decode a cut-short mp3 up to its last whole frame (with a warning)
    instead of refusing it (corpus audio, whose reader already checked the piece).
    """
    from livedance.audio.io import load_audio
    from livedance.errors import check_readable_file

    p = check_readable_file(path)
    cdir = cache_dir()
    out: dict[str, np.ndarray] = {}
    missing = []
    for k in kinds:
        f = cdir / f"{_key(p, k, sr)}.{k}.npy" if cdir else None
        if f is not None and f.exists():
            try:
                out[k] = np.load(f, allow_pickle=False)
                continue
            except (OSError, ValueError):
                pass  # a damaged cache entry is simply recomputed
        missing.append(k)
    if missing:
        if y is None:
            y, _ = load_audio(p, sr=sr, allow_truncated=allow_truncated)
        new = compute_features(y, sr, tuple(missing))
        for k, X in new.items():
            out[k] = X
            if cdir is not None:
                f = cdir / f"{_key(p, k, sr)}.{k}.npy"
                tmp = f.with_name(f".{f.name}.{os.getpid()}.tmp")
                try:
                    with open(tmp, "wb") as fh:
                        np.save(fh, X)
                    os.replace(tmp, f)
                except OSError:
                    tmp.unlink(missing_ok=True)
    return out


def _worker(args):
    path, kinds, sr, allow_truncated = args
    return song_features(path, kinds, sr, allow_truncated=allow_truncated)


def many_song_features(paths: list[Path], kinds: tuple[str, ...] = ("cscc", "mfcc"),
                       sr: int = SR, n_jobs: int = 2, progress=None,
                       allow_truncated: bool = False) -> list[dict[str, np.ndarray]]:
    """:func:`song_features` of many files, ``n_jobs`` processes; ``progress(i)`` per file done."""
    jobs = [(str(p), kinds, sr, allow_truncated) for p in paths]
    if n_jobs <= 1 or len(jobs) <= 1:
        res = []
        for j in jobs:
            res.append(_worker(j))
            if progress:
                progress(1)
        return res
    with ProcessPoolExecutor(max_workers=n_jobs) as ex:
        res = []
        for r in ex.map(_worker, jobs):
            res.append(r)
            if progress:
                progress(1)
        return res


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
