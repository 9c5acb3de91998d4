"""Audio decoding: mp3, wav, flac and ogg to mono float32 at a requested rate.

:func:`load_audio` decodes a whole file; :func:`stream_audio` yields fixed-size blocks with
constant memory (the file is read and resampled incrementally), for long files and for
replay-as-live.  Every problem with the input is a one-line :class:`LivedanceError`.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile as sf

from livedance.errors import LivedanceError, check_readable_file

#: File extensions livedance decodes (through libsndfile).
SUPPORTED_EXTENSIONS = (".wav", ".flac", ".ogg", ".oga", ".mp3", ".aif", ".aiff")


@dataclass(frozen=True)
class AudioInfo:
    """What a file holds: ``samplerate`` (Hz), ``channels``, ``frames`` (samples per channel)."""

    path: Path
    samplerate: int
    channels: int
    frames: int
    format: str

    @property
    def duration(self) -> float:
        """Length in seconds."""
        return self.frames / float(self.samplerate)


def _open(path: str | os.PathLike) -> tuple[Path, sf.SoundFile]:
    p = check_readable_file(path)
    ext = p.suffix.lower()
    if ext not in SUPPORTED_EXTENSIONS:
        raise LivedanceError(
            f"{p}: unsupported audio format '{ext or '(none)'}' "
            f"(supported: {', '.join(e.lstrip('.') for e in SUPPORTED_EXTENSIONS)})"
        )
    try:
        f = sf.SoundFile(str(p))
    except (sf.LibsndfileError, RuntimeError, TypeError) as exc:
        reason = str(exc).split(":")[-1].strip() or "unknown format"
        raise LivedanceError(f"{p}: not a readable {ext.lstrip('.')} audio file ({reason})") from exc
    if f.samplerate <= 0 or f.channels <= 0:
        f.close()
        raise LivedanceError(f"{p}: invalid audio header (rate {f.samplerate}, {f.channels} ch)")
    return p, f


def audio_info(path: str | os.PathLike) -> AudioInfo:
    """Read a file's header (rate, channels, length) without decoding it."""
    p, f = _open(path)
    with f:
        return AudioInfo(p, f.samplerate, f.channels, f.frames, f.format)


def _to_mono(block: np.ndarray) -> np.ndarray:
    if block.ndim == 2:
        block = block.mean(axis=1)
    return np.ascontiguousarray(block, dtype=np.float32)


def _check_finite(p: Path, y: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(y)):
        raise LivedanceError(f"{p}: audio contains NaN or infinite samples")
    return y


def load_audio(
    path: str | os.PathLike,
    sr: int | None = None,
    offset: float = 0.0,
    duration: float | None = None,
) -> tuple[np.ndarray, int]:
    """Decode ``path`` to mono float32.

    Parameters
    ----------
    sr: output rate in Hz (``None`` keeps the file's rate); resampled with soxr (VHQ).
    offset, duration: seconds to skip and to read (``None`` reads to the end).

    Returns ``(y, sr)`` with ``y`` of shape ``(n_samples,)`` in [-1, 1].
    """
    p, f = _open(path)
    with f:
        native = f.samplerate
        start = int(round(offset * native))
        if start:
            if start >= f.frames:
                raise LivedanceError(f"{p}: offset {offset:.2f} s is past the end of the audio")
            f.seek(start)
        n = -1 if duration is None else int(round(duration * native))
        try:
            data = f.read(n, dtype="float32", always_2d=True)
        except (sf.LibsndfileError, RuntimeError) as exc:
            raise LivedanceError(f"{p}: audio data is corrupt or truncated ({exc})") from exc
    y = _to_mono(data)
    if y.size == 0:
        raise LivedanceError(f"{p}: contains no audio samples")
    _check_finite(p, y)
    if sr is not None and sr != native:
        y = resample(y, native, sr)
    return y, (sr or native)


def resample(y: np.ndarray, sr_in: int, sr_out: int) -> np.ndarray:
    """Resample a mono signal ``(n,)`` from ``sr_in`` to ``sr_out`` Hz (soxr, very high quality)."""
    if sr_in == sr_out:
        return np.asarray(y, dtype=np.float32)
    import soxr

    return soxr.resample(np.asarray(y, dtype=np.float32), sr_in, sr_out, quality="VHQ").astype(
        np.float32, copy=False
    )


def stream_audio(
    path: str | os.PathLike, sr: int | None = None, block_size: int = 1024
) -> Iterator[np.ndarray]:
    """Yield mono float32 blocks of ``block_size`` samples at ``sr`` Hz (the last may be shorter).

    Memory stays constant whatever the file length: the file is decoded and resampled
    incrementally.  Concatenating the blocks equals :func:`load_audio` up to resampler edge
    effects (identical when no resampling is needed).
    """
    if block_size <= 0:
        raise LivedanceError(f"block size must be positive, got {block_size}")
    p, f = _open(path)
    with f:
        native = f.samplerate
        rs = None
        if sr is not None and sr != native:
            import soxr

            rs = soxr.ResampleStream(native, sr, 1, dtype="float32", quality="VHQ")
        read = max(256, int(block_size * native / (sr or native)))
        pending = np.zeros(0, dtype=np.float32)
        got_any = False
        while True:
            try:
                data = f.read(read, dtype="float32", always_2d=True)
            except (sf.LibsndfileError, RuntimeError) as exc:
                raise LivedanceError(f"{p}: audio data is corrupt or truncated ({exc})") from exc
            last = len(data) < read
            y = _check_finite(p, _to_mono(data))
            if rs is not None:
                y = rs.resample_chunk(y, last=last)
            if y.size:
                got_any = True
                pending = np.concatenate([pending, y]) if pending.size else y
            while pending.size >= block_size:
                yield pending[:block_size].copy()
                pending = pending[block_size:]
            if last:
                break
        if pending.size:
            yield pending.copy()
        if not got_any:
            raise LivedanceError(f"{p}: contains no audio samples")


def write_audio(path: str | os.PathLike, y: np.ndarray, sr: int) -> None:
    """Write a mono or ``(n, channels)`` float signal; the format follows the extension."""
    from livedance.errors import atomic_output

    p = Path(path)
    ext = p.suffix.lower()
    if ext not in SUPPORTED_EXTENSIONS:
        raise LivedanceError(f"{p}: cannot write format '{ext}'")
    fmt = {".wav": "WAV", ".flac": "FLAC", ".ogg": "OGG", ".oga": "OGG", ".mp3": "MP3",
           ".aif": "AIFF", ".aiff": "AIFF"}[ext]
    subtype = {"WAV": "PCM_16", "FLAC": "PCM_16", "AIFF": "PCM_16", "OGG": "VORBIS",
               "MP3": "MPEG_LAYER_III"}[fmt]
    with atomic_output(p) as tmp:
        sf.write(str(tmp), np.clip(y, -1.0, 1.0), sr, format=fmt, subtype=subtype)
