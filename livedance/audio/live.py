"""Live audio: a sound-card input through PortAudio, and replay of a file as if it were live.

Both sources yield mono float32 blocks ``(block_size,)`` at the requested rate and are used the
same way (``with source: for block in source.blocks(): ...``), so the streaming engine does not
care where the music comes from.  A sound-card input also keeps an :class:`InputTimeline`:
when each delivered sample reached the converter (PortAudio's ADC time of its block), on the
wall clock, so the sinks can put what the engine hears late back on the room's time.
:class:`TimedPlayback` is the other side: a signal played through an output stream, with the
time each block reached the DAC (the replay-based latency tests and ``bench/latency.py``).
sounddevice/PortAudio is imported lazily: nothing else in livedance needs it, and where
PortAudio is missing the live path says in one line how to install it.
"""

from __future__ import annotations

import os
import queue
import threading
import time
import warnings
from collections import deque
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


class InputTimeline:
    """When each delivered sample of a live input reached the converter, on the wall clock.

    PortAudio tells with every input block when its first sample was captured at the ADC
    (``inputBufferAdcTime``) and when the callback was called (``currentTime``), both on the
    stream's own clock.  The stream clock is put on the wall clock (``time.time()``) by the
    smallest ``arrival - currentTime`` over the last ``offset_window`` blocks (``arrival`` =
    ``time.time()`` in the callback, never early, late by whatever kept the callback waiting,
    such as the GIL).  Each block then says where the delivered stream's sample 0 lies on the
    wall clock (its ADC time minus its place in the stream, s); :attr:`base` is the median of
    the last ``window`` blocks, so a block reported oddly (PulseAudio's ALSA plugin reports the
    first ones up to a few hundred ms off while the stream starts) or a burst of late
    callbacks does not move it, and a drift between the converter's and the system's clocks
    is followed.  Blocks dropped before delivery are not counted: their samples are not in
    the stream, and the next block's ADC time says so.  Where the host API reports no ADC time
    (0), a block's first sample is taken to have reached the converter ``fallback`` s (default
    the block's length) before the callback (:attr:`reported` is then ``False``).

    Parameters
    ----------
    sr : int
        The stream's sample rate, Hz.
    window : int
        Blocks whose median place the stream on the wall clock.
    offset_window : int
        Blocks over which the stream clock's offset to the wall clock is the smallest.
    fallback : float, optional
        Seconds from a block's first sample at the converter to its callback, where PortAudio
        does not say (default: the block's length).

    Every history kept is bounded (the windows), so a night costs no more per block than a
    minute.
    """

    def __init__(self, sr: int, window: int = 32, offset_window: int = 256,
                 fallback: float | None = None):
        self.sr = int(sr)
        self.fallback = fallback
        self._bases: deque = deque(maxlen=int(window))
        self._offsets: deque = deque(maxlen=int(offset_window))
        self._delays: deque = deque(maxlen=int(offset_window))
        self.samples = 0  #: samples delivered so far
        self.blocks = 0  #: blocks delivered so far
        self.reported = True  #: the host API reports ADC times (else the fallback)
        self.base = float("nan")  #: wall time (``time.time()`` s) of stream sample 0

    def add(self, n: int, adc: float, current: float, arrival: float) -> None:
        """Record the next delivered block.

        Parameters
        ----------
        n : int
            Its samples.
        adc, current : float
            PortAudio's ``inputBufferAdcTime`` and ``currentTime`` of its callback, s on the
            stream's clock (0: not reported).
        arrival : float
            ``time.time()`` in its callback, s.
        """
        fb = n / self.sr if self.fallback is None else float(self.fallback)
        if current > 0:
            self._offsets.append(arrival - current)
            if 0 < adc <= current:
                delay = current - adc
            else:
                delay, self.reported = fb, False
            adc_wall = current + min(self._offsets) - delay
        else:
            delay, self.reported = fb, False
            adc_wall = arrival - delay
        self._delays.append(delay)
        self._bases.append(adc_wall - self.samples / self.sr)
        self.base = float(np.median(self._bases))
        self.samples += int(n)
        self.blocks += 1

    @property
    def heard(self) -> float:
        """Stream time delivered so far, s."""
        return self.samples / self.sr

    def wall_of(self, t: float) -> float:
        """Wall-clock time (``time.time()`` s) at which stream time ``t`` (s) reached the
        converter (``nan`` before the first block)."""
        return self.base + t

    def latency(self, q: float = 50.0, last: int | None = None) -> float:
        """The input latency as reported: the ``q``-th percentile, over the recent blocks (the
        ``last`` ones if given), of the time from a block's first sample at the converter to
        its callback (s; ``nan`` before the first block)."""
        if not self._delays:
            return float("nan")
        d = self._delays if last is None else list(self._delays)[-int(last):]
        return float(np.percentile(d, q))


class LiveInput:
    """Blocks from a sound-card input (PortAudio), mixed to mono.

    Parameters
    ----------
    device: PortAudio device index or (part of a) name; ``None`` = the default input.
    sr: sample rate in Hz; block_size: samples per block; channels: channels to open (mixed).
    max_queue: blocks buffered between the audio thread and the consumer; when the consumer
        falls behind, the oldest blocks are dropped and counted in :attr:`dropped`.

    :attr:`timeline` (:class:`InputTimeline`) says when each delivered sample reached the
    converter; :attr:`latency` is PortAudio's nominal input latency (s) once started.
    """

    def __init__(self, device: int | str | None = None, sr: int = 44100, block_size: int = 512,
                 channels: int = 1, max_queue: int = 64):
        self.device, self.sr, self.block_size = device, int(sr), int(block_size)
        self.channels, self.max_queue = int(channels), int(max_queue)
        self.dropped = 0
        self.overflows = 0
        self.latency = float("nan")
        self.timeline = InputTimeline(self.sr)
        self._q: queue.Queue = queue.Queue(maxsize=self.max_queue)
        self._stream = None

    def _callback(self, indata, frames, time_info, status) -> None:
        arrival = time.time()
        if status and status.input_overflow:
            self.overflows += 1
        block = indata.mean(axis=1).astype(np.float32) if indata.shape[1] > 1 else \
            indata[:, 0].astype(np.float32)
        item = (block, float(time_info.inputBufferAdcTime), float(time_info.currentTime),
                arrival)
        try:
            self._q.put_nowait(item)
        except queue.Full:
            try:
                self._q.get_nowait()
            except queue.Empty:
                pass
            self.dropped += 1
            self._q.put_nowait(item)

    def start(self) -> LiveInput:
        sd = sounddevice()
        try:
            self._stream = sd.InputStream(
                samplerate=self.sr, blocksize=self.block_size, device=self.device,
                channels=self.channels, dtype="float32", callback=self._callback)
            self.latency = float(self._stream.latency)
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
        """Yield blocks as they arrive (``duration`` seconds, or until stopped); each is
        entered in :attr:`timeline` as it is handed on.

        Raises :class:`LivedanceError` if the device delivers nothing for ``timeout`` s.
        """
        if self._stream is None:
            self.start()
        n_max = None if duration is None else int(np.ceil(duration * self.sr / self.block_size))
        n = 0
        while n_max is None or n < n_max:
            try:
                block, adc, current, arrival = self._q.get(timeout=timeout)
            except queue.Empty:
                raise LivedanceError(
                    f"audio input delivered no sound for {timeout:g} s (device stalled?)"
                ) from None
            self.timeline.add(len(block), adc, current, arrival)
            yield block
            n += 1


class TimedPlayback:
    """A signal played through a PortAudio output, with the time each block reached the DAC.

    For measuring a live input against the truth: what is played here into a PulseAudio null
    sink is heard from its monitor, and :meth:`sounded` says when any moment of the signal
    actually sounded, from PortAudio's ``outputBufferDacTime`` of the block that carried it
    (put on the wall clock as :class:`InputTimeline` does).  Every callback is recorded (a
    measuring tool: its memory grows with the signal, ~40 bytes per block).  Through
    PulseAudio's ALSA plugin the DAC reports settle over the stream's first seconds (seen
    drifting by 8 ms over the first 4 s, then within ±0.7 ms of a monitor's ADC times):
    measure from 3 s on.

    Parameters
    ----------
    y : ndarray, shape (n,)
        Mono samples.
    sr : int
        Their rate, Hz.
    device : int or str, optional
        The output device (default: PortAudio's default output).
    latency : str or float
        PortAudio's output latency setting (``"high"``: on PulseAudio's ALSA plugin the DAC
        times then agree with a monitor's ADC times within ±1.6 ms, against 5–7 ms with a
        0.1-s buffer, and a busy machine rarely underflows).  Blocks PortAudio flags as
        underflowed are counted in :attr:`underflows`; :meth:`gaps` says where the signal
        sounded with a gap (those, and every jump of the DAC timeline: ALSA recovers some
        underruns without a flag).
    """

    def __init__(self, y: np.ndarray, sr: int, device=None, latency: str | float = "high"):
        self.y = np.ascontiguousarray(y, dtype=np.float32).reshape(-1)
        self.sr, self.device, self.latency = int(sr), device, latency
        self._pos = 0
        self._log: list[tuple[int, int, float, float, float]] = []
        self._done = threading.Event()
        self._stream = None
        self._latency = 0.0
        self.underflows = 0
        self._flagged: list[float] = []

    def _callback(self, outdata, frames, time_info, status) -> None:
        arrival = time.time()
        if status and status.output_underflow:
            self.underflows += 1
            self._flagged.append(arrival)
        pos = self._pos
        n = max(0, min(frames, len(self.y) - pos))
        outdata[:n, 0] = self.y[pos:pos + n]
        outdata[n:] = 0.0
        self._log.append((pos, frames, float(time_info.outputBufferDacTime),
                          float(time_info.currentTime), arrival))
        self._pos = pos + frames
        if pos >= len(self.y) + self.sr // 2:  # half a second of silence after the signal
            self._done.set()

    def start(self) -> TimedPlayback:
        sd = sounddevice()
        try:
            self._stream = sd.OutputStream(samplerate=self.sr, channels=1, dtype="float32",
                                           device=self.device, latency=self.latency,
                                           callback=self._callback)
            self._latency = float(self._stream.latency)
            self._stream.start()
        except Exception as exc:  # PortAudio errors are not a stable exception class
            self._stream = None
            raise LivedanceError(f"cannot open audio output {self.device or '(default)'} at "
                                 f"{self.sr} Hz: {str(exc).splitlines()[0]}") from exc
        return self

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until the signal has played (``True``) or ``timeout`` s passed."""
        return self._done.wait(timeout)

    def stop(self) -> None:
        if self._stream is not None:
            try:
                self._stream.abort()
                self._stream.close()
            finally:
                self._stream = None

    def __enter__(self) -> TimedPlayback:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def started(self) -> float:
        """Wall time (``time.time()`` s) at which the signal's first sample sounded (``nan``
        before the first block)."""
        return float(self.sounded(np.zeros(1))[0]) if self._log else float("nan")

    def _dac_wall(self, smooth: int = 33) -> tuple[np.ndarray, ...]:
        """``(pos, frames, DAC wall time)`` of every block played: the stream clock put on the
        wall clock by the smallest ``arrival - currentTime``, and each block's place on the
        DAC line (its DAC time less its position) the median of the ``smooth`` blocks around
        it.  Under load PulseAudio's ALSA plugin reports the DAC times of a block or a few
        off and then back (measured: excursions of 4–24 ms over 1–3 blocks): they do not
        move the samples, while a real step (a gap: the line does not come back) does."""
        log = np.array(self._log, dtype=float)
        pos, frames, dac, cur, arr = log.T
        ok = cur > 0
        off = float(np.min(arr[ok] - cur[ok])) if ok.any() else 0.0
        dac_wall = np.where(ok & (dac >= cur), dac + off,
                            np.where(ok, cur + off, arr) + self._latency)
        line = dac_wall - pos / self.sr
        h = smooth // 2
        if len(line) > smooth:
            padded = np.concatenate([np.full(h, line[0]), line, np.full(h, line[-1])])
            line = np.median(np.lib.stride_tricks.sliding_window_view(padded, smooth), axis=1)
        return pos, frames, line + pos / self.sr

    def gaps(self, jump: float = 0.003) -> np.ndarray:
        """Wall times (``time.time()`` s) at which the signal sounded with a gap: the blocks
        flagged as underflowed, and the steps of the DAC line by more than ``jump`` s."""
        if len(self._log) < 2:
            return np.asarray(self._flagged, dtype=float)
        pos, _, dac_wall = self._dac_wall()
        line = dac_wall - pos / self.sr
        at = dac_wall[1:][np.abs(np.diff(line)) > jump]
        return np.sort(np.concatenate([at, np.asarray(self._flagged, dtype=float)]))

    def sounded(self, t: np.ndarray) -> np.ndarray:
        """Wall-clock times (``time.time()`` s) at which signal times ``t (m,)`` (s) reached
        the DAC (``nan`` for those not played yet).

        The block that carried each sample gives it: its place on the DAC line (the median
        around it) plus the sample's place in it; a block without a reported DAC time is
        taken to reach the DAC the stream's output latency after its callback.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if not self._log:
            return np.full(len(t), np.nan)
        pos, frames, dac_wall = self._dac_wall()
        s = t * self.sr
        k = np.searchsorted(pos, s, side="right") - 1
        inside = (k >= 0) & (s < pos[np.maximum(k, 0)] + frames[np.maximum(k, 0)])
        k = np.maximum(k, 0)
        return np.where(inside, dac_wall[k] + (s - pos[k]) / self.sr, np.nan)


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


def play_timed(path: str | os.PathLike, times, device=None, timeout: float | None = None,
               nice: int = 0) -> dict:
    """Play an audio file through :class:`TimedPlayback` and say when given moments sounded.

    Parameters
    ----------
    path : path-like
        The file (played mono at its own rate).
    times : sequence of float
        Moments of the file, s (its beats).
    device : int or str, optional
        The output device.
    timeout : float, optional
        Seconds to wait for the end (default: the file's length + 10 s).
    nice : int
        Added to this process's niceness first where permitted (negative: a higher
        priority; on a loaded machine a starved output underflows and PulseAudio's ALSA
        plugin then reports DAC times off by tens of ms).

    Returns
    -------
    dict
        ``started`` (wall time its first sample sounded, ``time.time()`` s), ``sounded``
        (each of ``times`` on the wall clock, s; ``None`` where not played), ``gaps``
        (:meth:`TimedPlayback.gaps`) and ``underflows``.

    Meant to run in a process of its own (``python -c``), as ``tests/test_latency.py`` and
    ``bench/latency.py`` do: an output callback in a busy process (a receiver parsing 60
    bundles a second) waits for the GIL and the output underflows.  Measured under a load of
    5 on 2 cores: at the usual priority two underflows in 28 s (the DAC line jumped by 25 and
    65 ms), at ``nice=-10`` none (the line within ±1.2 ms).
    """
    if nice:
        try:
            os.nice(nice)
        except OSError:  # not permitted: play at the usual priority
            pass
    y, sr = load_audio(path)
    y = y.mean(axis=1) if y.ndim > 1 else y
    with TimedPlayback(y, sr, device=device) as pb:
        if not pb.wait(len(y) / sr + 10.0 if timeout is None else timeout):
            raise LivedanceError(f"{path}: the output did not finish playing")
    s = pb.sounded(np.asarray(times, dtype=float))
    return {"started": pb.started, "sounded": [None if not np.isfinite(v) else float(v)
                                               for v in s],
            "gaps": [float(g) for g in pb.gaps()], "underflows": int(pb.underflows)}
