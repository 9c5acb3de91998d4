"""Live audio: a sound-card input through PortAudio, and replay of a file as if it were live.

Both sources yield mono float32 blocks ``(block_size,)`` at the requested rate and are used the
same way (``with source: for block in source.blocks(): ...``), so the streaming engine does not
care where the music comes from.  sounddevice/PortAudio is imported lazily: nothing else in
livedance needs it, and where PortAudio is missing the live path says in one line how to
install it.
"""

from __future__ import annotations

import os
import queue
import time
import warnings
from collections.abc import Iterator

import numpy as np

from livedance.audio.io import audio_info, load_audio, stream_audio, strict_input
from livedance.errors import LivedanceError, LivedanceWarning

PORTAUDIO_HINT = (
    "PortAudio is not installed: install it (Debian/Ubuntu: 'sudo apt-get install "
    "libportaudio2'; macOS: 'brew install portaudio') to use live audio input"
)


def sounddevice():
    """Import and return :mod:`sounddevice`, or raise a one-line :class:`LivedanceError`."""
    try:
        import sounddevice as sd  # noqa: PLC0415 - lazy on purpose
    except (ImportError, OSError) as exc:
        raise LivedanceError(PORTAUDIO_HINT) from exc
    return sd


def list_input_devices() -> list[dict]:
    """Input-capable devices: ``[{index, name, channels, default_samplerate, default}]``."""
    sd = sounddevice()
    try:
        devs = sd.query_devices()
        default_in = sd.default.device[0]
    except Exception as exc:  # PortAudio errors are not a stable exception class
        raise LivedanceError(f"cannot list audio devices ({exc})") from exc
    return [
        {"index": i, "name": d["name"], "channels": d["max_input_channels"],
         "default_samplerate": d["default_samplerate"], "default": i == default_in}
        for i, d in enumerate(devs) if d["max_input_channels"] > 0
    ]


class LiveInput:
    """Blocks from a sound-card input (PortAudio), mixed to mono.

    Parameters
    ----------
    device: PortAudio device index or (part of a) name; ``None`` = the default input.
    sr: sample rate in Hz; block_size: samples per block; channels: channels to open (mixed).
    max_queue: blocks buffered between the audio thread and the consumer; when the consumer
        falls behind, the oldest blocks are dropped and counted in :attr:`dropped`.
    """

    def __init__(self, device: int | str | None = None, sr: int = 44100, block_size: int = 512,
                 channels: int = 1, max_queue: int = 64):
        self.device, self.sr, self.block_size = device, int(sr), int(block_size)
        self.channels, self.max_queue = int(channels), int(max_queue)
        self.dropped = 0
        self.overflows = 0
        self._q: queue.Queue = queue.Queue(maxsize=self.max_queue)
        self._stream = None

    def _callback(self, indata, frames, time_info, status) -> None:
        if status and status.input_overflow:
            self.overflows += 1
        block = indata.mean(axis=1).astype(np.float32) if indata.shape[1] > 1 else \
            indata[:, 0].astype(np.float32)
        try:
            self._q.put_nowait(block)
        except queue.Full:
            try:
                self._q.get_nowait()
            except queue.Empty:
                pass
            self.dropped += 1
            self._q.put_nowait(block)

    def start(self) -> LiveInput:
        sd = sounddevice()
        try:
            self._stream = sd.InputStream(
                samplerate=self.sr, blocksize=self.block_size, device=self.device,
                channels=self.channels, dtype="float32", callback=self._callback)
            self._stream.start()
        except Exception as exc:
            self._stream = None
            raise LivedanceError(
                f"cannot open audio input {self.device if self.device is not None else '(default)'}"
                f" at {self.sr} Hz: {str(exc).splitlines()[0]}") from exc
        return self

    def stop(self) -> None:
        if self._stream is not None:
            self._stream.stop()
            self._stream.close()
            self._stream = None

    def __enter__(self) -> LiveInput:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def blocks(self, duration: float | None = None, timeout: float = 2.0) -> Iterator[np.ndarray]:
        """Yield blocks as they arrive (``duration`` seconds, or until stopped).

        Raises :class:`LivedanceError` if the device delivers nothing for ``timeout`` s.
        """
        if self._stream is None:
            self.start()
        n_max = None if duration is None else int(np.ceil(duration * self.sr / self.block_size))
        n = 0
        while n_max is None or n < n_max:
            try:
                yield self._q.get(timeout=timeout)
            except queue.Empty:
                raise LivedanceError(
                    f"audio input delivered no sound for {timeout:g} s (device stalled?)"
                ) from None
            n += 1


class ReplayAsLive:
    """Files played as if they came from a sound card: blocks paced at real time.

    ``path``: one file, or a list played one after the other with ``pause`` seconds of
    silence between them (a set).  ``realtime=False`` yields as fast as the consumer takes them
    (for tests and offline runs); the blocks are identical either way.  Decoding is streamed
    (constant memory).  A cut file plays as far as it decodes (``allow_truncated`` as
    :func:`~livedance.audio.io.load_audio`); in a set, a song that fails part-way is warned
    about and the next one plays.
    """

    def __init__(self, path: str | os.PathLike | list, sr: int = 44100, block_size: int = 512,
                 realtime: bool = True, allow_truncated: bool | None = None,
                 pause: float = 0.0):
        self.paths = list(path) if isinstance(path, (list, tuple)) else [path]
        if not self.paths:
            raise LivedanceError("no audio file to play")
        if pause < 0:
            raise LivedanceError("the pause between songs must be >= 0 s")
        for p in self.paths:
            audio_info(p)  # validate now: a clear error before anything starts
        self.sr, self.block_size = int(sr), int(block_size)
        self.realtime, self.allow_truncated, self.pause = realtime, allow_truncated, float(pause)
        self.dropped = 0

    def __enter__(self) -> ReplayAsLive:
        return self

    def __exit__(self, *exc) -> None:
        pass

    def start(self) -> ReplayAsLive:
        return self

    def stop(self) -> None:
        pass

    def _all_blocks(self) -> Iterator[np.ndarray]:
        gap = int(round(self.pause * self.sr))
        for i, p in enumerate(self.paths):
            if i and gap:
                for a in range(0, gap, self.block_size):
                    yield np.zeros(min(self.block_size, gap - a), dtype=np.float32)
            try:
                yield from stream_audio(p, self.sr, self.block_size, self.allow_truncated)
            except LivedanceError as exc:
                if len(self.paths) == 1 or strict_input():
                    raise
                warnings.warn(f"{exc}; the set goes on with the next song", LivedanceWarning,
                              stacklevel=2)

    def blocks(self, duration: float | None = None) -> Iterator[np.ndarray]:
        t0 = time.perf_counter()
        sent = 0
        for block in self._all_blocks():
            if duration is not None and sent >= duration * self.sr:
                return
            if self.realtime:
                due = t0 + sent / self.sr
                wait = due - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
            sent += len(block)
            yield block

    def audio(self, sr: int | None = None, duration: float | None = None
              ) -> tuple[np.ndarray, int]:
        """The whole programme as one signal (to play it): the files at ``sr`` (default the
        first file's rate) with the pauses, cut at ``duration`` s."""
        parts, rate = [], sr
        for i, p in enumerate(self.paths):
            y, rate = load_audio(p, sr=rate, allow_truncated=self.allow_truncated)
            if i:
                parts.append(np.zeros((int(round(self.pause * rate)),) + y.shape[1:], y.dtype))
            parts.append(y)
        y = np.concatenate(parts)
        if duration is not None:
            y = y[: int(round(duration * rate))]
        return y, rate
