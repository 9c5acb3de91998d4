"""Audio decoding: mp3, wav, flac and ogg to mono float32 at a requested rate.

:func:`load_audio` decodes a whole file; :func:`stream_audio` yields fixed-size blocks with
constant memory (the file is read and resampled incrementally), for long files and for
replay-as-live.  Every problem with the input is a one-line :class:`LivedanceError`.
"""

from __future__ import annotations

import contextlib
import os
import struct
import sys
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile as sf
import soxr

from livedance.errors import (
    LivedanceError,
    LivedanceWarning,
    atomic_output,
    check_readable_file,
    display_path,
)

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
    q = display_path(p)
    ext = p.suffix.lower()
    if ext not in SUPPORTED_EXTENSIONS:
        raise LivedanceError(
            f"{q}: unsupported audio format '{ext or '(none)'}' "
            f"(supported: {', '.join(e.lstrip('.') for e in SUPPORTED_EXTENSIONS)})"
        )
    try:
        with quiet_stderr():
            f = sf.SoundFile(str(p))
    except (sf.LibsndfileError, RuntimeError, TypeError) as exc:
        raise LivedanceError(
            f"{q}: not a readable {ext.lstrip('.')} audio file (unrecognised or corrupt data)"
        ) from exc
    if f.samplerate <= 0 or f.channels <= 0:
        f.close()
        raise LivedanceError(f"{q}: invalid audio header (rate {f.samplerate}, {f.channels} ch)")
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
        raise LivedanceError(f"{display_path(p)}: audio contains NaN or infinite samples")
    return y


def strict_input() -> bool:
    """Whether damaged input is refused rather than used as far as it goes: ``livedance
    --strict`` (it sets ``LIVEDANCE_STRICT=1`` for the run, worker processes included)."""
    return os.environ.get("LIVEDANCE_STRICT", "").strip().lower() not in ("", "0", "no", "off")


def cut_short(p: Path, kept_s: float, total_s: float | None = None,
              allow: bool | None = None) -> None:
    """The rule for a cut file: one warning naming it and the seconds kept, or (strict, or
    ``allow=False``) a one-line :class:`LivedanceError`."""
    allow = (not strict_input()) if allow is None else allow
    of = f" of the {total_s:.2f} s its header announces" if total_s and total_s > kept_s else ""
    msg = f"{display_path(p)}: cut short: {kept_s:.2f} s of audio decode{of}"
    if not allow:
        raise LivedanceError(msg + " (refused: --strict)" if strict_input() else msg)
    try:
        key = (str(p.resolve()), p.stat().st_mtime_ns)
    except OSError:
        key = (str(p), 0)
    if key not in _cut_warned:  # once per file, however many times a command decodes it
        _cut_warned.add(key)
        warnings.warn(msg + "; using them", LivedanceWarning, stacklevel=2)


_cut_warned: set[tuple[str, int]] = set()


def _read_salvaging(p: Path, f: sf.SoundFile, n: int, start: int
                    ) -> tuple[np.ndarray, bool]:
    """``f.read(n)`` (``n < 0``: to the end) as ``(n, channels)`` float32; when the decoder
    fails part-way (a cut or damaged FLAC, a broken frame), the blocks decoded before the
    failure and ``True``."""
    try:
        with quiet_stderr():
            return f.read(n, dtype="float32", always_2d=True), False
    except (sf.LibsndfileError, RuntimeError):
        pass
    parts, got = [], 0
    block = 4096
    with quiet_stderr():
        try:
            with sf.SoundFile(str(p)) as g:
                if start:
                    g.seek(start)
                while n < 0 or got < n:
                    k = block if n < 0 else min(block, n - got)
                    try:
                        d = g.read(k, dtype="float32", always_2d=True)
                    except (sf.LibsndfileError, RuntimeError):
                        break
                    parts.append(d)
                    got += len(d)
                    if len(d) < k:
                        break
        except (sf.LibsndfileError, RuntimeError):
            pass
    data = np.concatenate(parts) if parts else np.zeros((0, f.channels), np.float32)
    if not len(data):
        raise LivedanceError(f"{display_path(p)}: audio data is corrupt (nothing decodes)")
    return data, True


def load_audio(
    path: str | os.PathLike,
    sr: int | None = None,
    offset: float = 0.0,
    duration: float | None = None,
    allow_truncated: bool | None = None,
) -> tuple[np.ndarray, int]:
    """Decode ``path`` to mono float32.

    Parameters
    ----------
    sr: output rate in Hz (``None`` keeps the file's rate); resampled with soxr (VHQ).
    offset, duration: seconds to skip and to read (``None`` reads to the end).
    allow_truncated: a cut file (see the module notes) is decoded as far as it goes, with one
        warning (``True``), or refused (``False``); ``None`` (default): refused only in strict
        mode (:func:`strict_input`).

    Returns ``(y, sr)`` with ``y`` of shape ``(n_samples,)`` in [-1, 1].
    """
    p, f = _open(path)
    with f:
        native = f.samplerate
        cut = container_cut(p, f)
        start = int(round(offset * native))
        if start:
            if start >= f.frames:
                raise LivedanceError(f"{display_path(p)}: offset {offset:.2f} s is past the end "
                                     "of the audio")
            f.seek(start)
        n = -1 if duration is None else int(round(duration * native))
        expected = f.frames - start if n < 0 else min(n, f.frames - start)
        data, failed = _read_salvaging(p, f, n, start)
    if cut is None:
        cut = _decoded_short(p, start + len(data), start + expected, native, failed)
    elif n < 0:  # decoded to the end: say exactly how much
        cut = ((start + len(data)) / native, cut[1])
    if cut is not None:
        cut_short(p, *cut, allow=allow_truncated)
    y = _to_mono(data)
    if y.size == 0:
        raise LivedanceError(f"{display_path(p)}: contains no audio samples")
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


def _mp3_walk(path: str | os.PathLike) -> tuple[bool, float]:
    """Walk the MPEG audio frame headers: ``(cut, seconds in whole frames)``; ``cut`` when the
    last frame is cut short."""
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
            return False, 0.0
        pos, n_frames, seconds = start, 0, 0.0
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
                length, spf = (12 * br // rate + pad) * 4, 384
            elif layer == 3 and not mpeg1:
                length, spf = 72 * br // rate + pad, 576
            else:
                length, spf = 144 * br // rate + pad, 1152
            if pos + length > size:
                return n_frames > 0, seconds
            pos += length
            n_frames += 1
            seconds += spf / rate
        return False, seconds


def mp3_is_truncated(path: str | os.PathLike) -> bool:
    """Walk the MPEG audio frame headers; ``True`` if the last frame is cut short.

    The frame lengths in the headers say where every frame ends, so a file cut at an arbitrary
    byte almost always ends inside a frame.  (Xing/LAME duration headers are not trusted: real
    files often carry wrong ones.)  Trailing ID3v1/APE tags and junk after the last frame are
    allowed.  Reads only the 4-byte headers (seeking), so it is cheap on long files.
    """
    return _mp3_walk(path)[0]


def _wav_cut(path: Path) -> tuple[int, int] | None:
    """``(bytes of sample data present, bytes the data chunk announces)`` of a RIFF WAV whose
    data chunk runs past the end of the file, else ``None`` (a streamed WAV's 0 or 0xFFFFFFFF
    size means "unknown" and is not a cut)."""
    with open(path, "rb") as fh:
        size = fh.seek(0, 2)
        fh.seek(0)
        if fh.read(4) != b"RIFF":
            return None
        fh.seek(12)
        pos = 12
        while pos + 8 <= size:
            fh.seek(pos)
            cid, n = struct.unpack("<4sI", fh.read(8))
            if cid == b"data":
                have = size - pos - 8
                if n in (0, 0xFFFFFFFF) or have >= n:
                    return None
                return have, n
            pos += 8 + n + (n & 1)
    return None


def _ogg_cut(path: Path) -> bool:
    """An Ogg file whose last page is incomplete, or that never ends its stream (no page with
    the end-of-stream flag): the end of the file is missing."""
    with open(path, "rb") as fh:
        size = fh.seek(0, 2)
        pos, eos, pages = 0, False, 0
        while pos + 27 <= size:
            fh.seek(pos)
            h = fh.read(27)
            if h[:4] != b"OggS":
                break  # trailing junk after the stream
            table = fh.read(h[26])
            length = 27 + h[26] + sum(table)
            if len(table) < h[26] or pos + length > size:
                return True
            eos |= bool(h[5] & 0x04)
            pages += 1
            pos += length
        return pages > 0 and not eos


def container_cut(p: Path, f: sf.SoundFile) -> tuple[float, float | None] | None:
    """``(seconds kept, seconds announced or None)`` when the container shows that the file is
    cut short (mp3, WAV, Ogg; cheap: only headers are read), else ``None``."""
    ext = p.suffix.lower()
    try:
        if ext == ".mp3":
            cut, seconds = _mp3_walk(p)
            return (seconds, None) if cut else None
        if ext == ".wav":
            c = _wav_cut(p)
            if c is None:
                return None
            per_second = max(1, f.samplerate * f.channels * _sample_bytes(f))
            return c[0] / per_second, c[1] / per_second
        if ext in (".ogg", ".oga"):
            return (f.frames / f.samplerate, None) if _ogg_cut(p) else None
    except (OSError, struct.error, IndexError):
        return None
    return None


def _sample_bytes(f: sf.SoundFile) -> int:
    return {"PCM_S8": 1, "PCM_U8": 1, "PCM_16": 2, "PCM_24": 3, "PCM_32": 4, "FLOAT": 4,
            "DOUBLE": 8, "ULAW": 1, "ALAW": 1}.get(f.subtype, 2)


def _decoded_short(p: Path, got: int, expected: int, sr: int, failed: bool
                   ) -> tuple[float, float | None] | None:
    """A decoder that failed part-way, or a file that decodes to much less than its header
    promises (FLAC, AIFF): ``(seconds kept, seconds announced)``."""
    if failed or (expected > 0 and got < 0.98 * expected - sr * 0.1):
        return got / sr, expected / sr
    return None


def resample(y: np.ndarray, sr_in: int, sr_out: int) -> np.ndarray:
    """Resample a mono signal ``(n,)`` from ``sr_in`` to ``sr_out`` Hz (soxr, very high quality)."""
    if sr_in == sr_out:
        return np.asarray(y, dtype=np.float32)
    return soxr.resample(np.asarray(y, dtype=np.float32), sr_in, sr_out, quality="VHQ").astype(
        np.float32, copy=False
    )


#: the fewest frames :func:`stream_audio` asks the decoder for at a time (93 ms at 44.1 kHz)
READ_FRAMES = 4096


def stream_audio(
    path: str | os.PathLike,
    sr: int | None = None,
    block_size: int = 1024,
    allow_truncated: bool | None = None,
) -> Iterator[np.ndarray]:
    """Yield mono float32 blocks of ``block_size`` samples at ``sr`` Hz (the last may be shorter).

    Memory stays constant whatever the file length: the file is decoded and resampled
    incrementally (:data:`READ_FRAMES` or a block's worth of frames a read, the larger).
    Concatenating the blocks equals :func:`load_audio` up to resampler edge
    effects (identical when no resampling is needed).  A cut file: as :func:`load_audio` (the
    warning comes when the cut is seen: at the start for mp3, WAV and Ogg, where the decoder
    stops otherwise).
    """
    if block_size <= 0:
        raise LivedanceError(f"block size must be positive, got {block_size}")
    p, f = _open(path)
    with f:
        native = f.samplerate
        cut = container_cut(p, f)
        if cut is not None:
            cut_short(p, *cut, allow=allow_truncated)
        rs = None
        if sr is not None and sr != native:
            rs = soxr.ResampleStream(native, sr, 1, dtype="float32", quality="VHQ")
        # at least READ_FRAMES a read: a decoder call, a stderr redirect and a resampler call
        # per 512-sample block cost a live night 1 % of a core, and the blocks are the same
        # (the resampler's output does not depend on how its input is cut)
        read = max(READ_FRAMES, int(block_size * native / (sr or native)))
        pending = np.zeros(0, dtype=np.float32)
        got_any = False
        decoded = 0
        while True:
            failed = False
            try:
                with quiet_stderr():
                    data = f.read(read, dtype="float32", always_2d=True)
            except (sf.LibsndfileError, RuntimeError) as exc:
                if not decoded:
                    raise LivedanceError(f"{display_path(p)}: audio data is corrupt "
                                         f"({exc})") from exc
                data, failed = np.zeros((0, f.channels), np.float32), True
            last = len(data) < read
            decoded += len(data)
            if last and cut is None:
                short = _decoded_short(p, decoded, f.frames, native, failed)
                if short is not None:
                    cut_short(p, *short, allow=allow_truncated)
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
            raise LivedanceError(f"{display_path(p)}: contains no audio samples")


def write_audio(path: str | os.PathLike, y: np.ndarray, sr: int) -> None:
    """Write a mono or ``(n, channels)`` float signal; the format follows the extension."""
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
