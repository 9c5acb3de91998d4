"""Audio decoding: mp3, wav, flac and ogg to mono float32 at a requested rate.

:func:`load_audio` decodes a whole file; :func:`stream_audio` yields fixed-size blocks with
constant memory (the file is read and resampled incrementally), for long files and for
replay-as-live.  Every problem with the input is a one-line :class:`LivedanceError`.
"""

from __future__ import annotations

import contextlib
import os
import sys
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


@contextlib.contextmanager
def quiet_stderr():
    """Silence C-library chatter (mpg123 warnings) on file descriptor 2 for the block.

    Decoders print to the process' stderr directly; livedance reports problems itself in one
    line.  Set ``LIVEDANCE_DEBUG=1`` to see the decoder's messages.
    """
    if os.environ.get("LIVEDANCE_DEBUG") == "1":
        yield
        return
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


def _open(path: str | os.PathLike) -> tuple[Path, sf.SoundFile]:
    p = check_readable_file(path)
    ext = p.suffix.lower()
    if ext not in SUPPORTED_EXTENSIONS:
        raise LivedanceError(
            f"{p}: unsupported audio format '{ext or '(none)'}' "
            f"(supported: {', '.join(e.lstrip('.') for e in SUPPORTED_EXTENSIONS)})"
        )
    try:
        with quiet_stderr():
            f = sf.SoundFile(str(p))
    except (sf.LibsndfileError, RuntimeError, TypeError) as exc:
        raise LivedanceError(
            f"{p}: not a readable {ext.lstrip('.')} audio file (unrecognised or corrupt data)"
        ) from exc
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
    allow_truncated: bool = False,
) -> tuple[np.ndarray, int]:
    """Decode ``path`` to mono float32.

    Parameters
    ----------
    sr: output rate in Hz (``None`` keeps the file's rate); resampled with soxr (VHQ).
    offset, duration: seconds to skip and to read (``None`` reads to the end).
    allow_truncated: decode what a truncated file holds (with a warning) instead of raising.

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
        expected = f.frames - start if n < 0 else min(n, f.frames - start)
        try:
            with quiet_stderr():
                data = f.read(n, dtype="float32", always_2d=True)
        except (sf.LibsndfileError, RuntimeError) as exc:
            raise LivedanceError(f"{p}: audio data is corrupt or truncated ({exc})") from exc
    _check_complete(p, len(data), expected, native, allow_truncated)
    y = _to_mono(data)
    if y.size == 0:
        raise LivedanceError(f"{p}: contains no audio samples")
    _check_finite(p, y)
    if sr is not None and sr != native:
        y = resample(y, native, sr)
    return y, (sr or native)


_MP3_BITRATES = {  # kbit/s by (MPEG-1?, layer) and index 1..14
    (True, 1): [32, 64, 96, 128, 160, 192, 224, 256, 288, 320, 352, 384, 416, 448],
    (True, 2): [32, 48, 56, 64, 80, 96, 112, 128, 160, 192, 224, 256, 320, 384],
    (True, 3): [32, 40, 48, 56, 64, 80, 96, 112, 128, 160, 192, 224, 256, 320],
    (False, 1): [32, 48, 56, 64, 80, 96, 112, 128, 144, 160, 176, 192, 224, 256],
    (False, 2): [8, 16, 24, 32, 40, 48, 56, 64, 80, 96, 112, 128, 144, 160],
}
_MP3_RATES = {3: (44100, 48000, 32000), 2: (22050, 24000, 16000), 0: (11025, 12000, 8000)}


def mp3_is_truncated(path: str | os.PathLike) -> bool:
    """Walk the MPEG audio frame headers; ``True`` if the last frame is cut short.

    The frame lengths in the headers say where every frame ends, so a file cut at an arbitrary
    byte almost always ends inside a frame.  (Xing/LAME duration headers are not trusted: real
    files often carry wrong ones.)  Trailing ID3v1/APE tags and junk after the last frame are
    allowed.  Reads only the 4-byte headers (seeking), so it is cheap on long files.
    """
    with open(path, "rb") as fh:
        size = fh.seek(0, 2)
        fh.seek(0)
        head = fh.read(10)
        pos = 0
        if head[:3] == b"ID3" and len(head) == 10:  # ID3v2: syncsafe size
            pos = 10 + ((head[6] & 0x7F) << 21 | (head[7] & 0x7F) << 14
                        | (head[8] & 0x7F) << 7 | (head[9] & 0x7F))
        fh.seek(pos)
        window = fh.read(65536)
        start = -1
        for i in range(len(window) - 1):  # first frame sync
            if window[i] == 0xFF and (window[i + 1] & 0xE0) == 0xE0:
                start = pos + i
                break
        if start < 0:
            return False
        pos, n_frames = start, 0
        while pos + 4 <= size:
            fh.seek(pos)
            h = fh.read(4)
            if h[0] != 0xFF or (h[1] & 0xE0) != 0xE0:
                break  # not a frame: a tag or trailing junk ends the stream
            ver, layer_bits = (h[1] >> 3) & 3, (h[1] >> 1) & 3
            br_i, sr_i, pad = h[2] >> 4, (h[2] >> 2) & 3, (h[2] >> 1) & 1
            if ver == 1 or layer_bits == 0 or br_i in (0, 15) or sr_i == 3:
                break
            layer = 4 - layer_bits
            mpeg1 = ver == 3
            key = (mpeg1, layer) if mpeg1 else (False, 1 if layer == 1 else 2)
            br = _MP3_BITRATES[key][br_i - 1] * 1000
            rate = _MP3_RATES[ver][sr_i]
            if layer == 1:
                length = (12 * br // rate + pad) * 4
            elif layer == 3 and not mpeg1:
                length = 72 * br // rate + pad
            else:
                length = 144 * br // rate + pad
            if pos + length > size:
                return n_frames > 0
            pos += length
            n_frames += 1
        return False


def _check_complete(p: Path, got: int, expected: int, sr: int, allow: bool = False) -> None:
    """A file that decodes to much less than its header promises is truncated or corrupt.

    For mp3 the frame headers decide (see :func:`mp3_is_truncated`), not the duration header.
    With ``allow`` a truncated file only warns (the decoded part is used).
    """
    msg = None
    if p.suffix.lower() == ".mp3":
        if mp3_is_truncated(p):
            msg = f"{p}: truncated mp3 (the last audio frame is cut short at {got / sr:.2f} s)"
    elif expected > 0 and got < 0.98 * expected - sr * 0.1:
        msg = (f"{p}: truncated or corrupt audio (decoded {got / sr:.2f} s of the "
               f"{expected / sr:.2f} s its header announces)")
    if msg is None:
        return
    if not allow:
        raise LivedanceError(msg)
    import warnings

    warnings.warn(msg + "; using the part that decodes", stacklevel=3)


def resample(y: np.ndarray, sr_in: int, sr_out: int) -> np.ndarray:
    """Resample a mono signal ``(n,)`` from ``sr_in`` to ``sr_out`` Hz (soxr, very high quality)."""
    if sr_in == sr_out:
        return np.asarray(y, dtype=np.float32)
    import soxr

    return soxr.resample(np.asarray(y, dtype=np.float32), sr_in, sr_out, quality="VHQ").astype(
        np.float32, copy=False
    )


def stream_audio(
    path: str | os.PathLike,
    sr: int | None = None,
    block_size: int = 1024,
    allow_truncated: bool = False,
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
        decoded = 0
        while True:
            try:
                with quiet_stderr():
                    data = f.read(read, dtype="float32", always_2d=True)
            except (sf.LibsndfileError, RuntimeError) as exc:
                raise LivedanceError(f"{p}: audio data is corrupt or truncated ({exc})") from exc
            last = len(data) < read
            decoded += len(data)
            if last:
                _check_complete(p, decoded, f.frames, native, allow_truncated)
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
