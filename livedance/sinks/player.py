"""Real-time playback: a :class:`FrameSource` feeds a :class:`Player` that owns the clock and
the sinks.

The source gives the frame of any output index (:class:`MotionSource` wraps a whole offline
:class:`~livedance.motion.synthesize.Motion`; :class:`StreamSource` takes frames pushed by a
live producer thread — the live engine, with :class:`~livedance.sinks.frames.FrameBuilder` —
through the same two members ``frame(i)`` and ``n_frames``).  The player asks
its clock what song time it is — :class:`AudioClock` follows the sound card's playback
position (the sample being heard now), :class:`WallClock` the monotonic wall clock — and sends
the frame due at that time to every sink.  When the machine is late it skips to the due frame
(counted in ``dropped``) rather than drifting behind the music; recording sinks
(``every_frame``) still receive the skipped frames, so a BVH take has every frame.
"""

from __future__ import annotations

import threading
import time
from contextlib import ExitStack
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from livedance.errors import LivedanceError
from livedance.sinks.base import Frame, Sink, StopPlayback


class FrameSource(Protocol):
    """Frames at ``fps`` from song time ``t0``: ``frame(i)`` is the frame at
    ``t0 + i / fps``; ``n_frames`` is ``None`` for an endless (live) source."""

    fps: float
    t0: float
    n_frames: int | None
    skeleton: object

    def frame(self, i: int) -> Frame: ...


# A source may return a frame with a smaller index than asked for when it has not produced
# the one asked for yet (a live producer behind the clock, :class:`StreamSource`): the player
# then sends the frames as they come instead of skipping ahead.


class MotionSource:
    """Frames of an offline :class:`~livedance.motion.synthesize.Motion`.

    Forward kinematics runs vectorised over blocks of ``block`` frames, computed when first
    asked for (one block is kept), so the per-frame cost is a slice.  ``beats (n,)`` s and
    ``beat_in_bar (n,)`` are the song's; beat positions, bar phase, tempo and beat times before
    the first or after the last beat are extrapolated with the first/last beat period.
    """

    def __init__(self, motion, skeleton, beats: np.ndarray, beat_in_bar: np.ndarray,
                 style: str = "", meter: int | None = None, block: int = 64):
        self.motion, self.skeleton = motion, skeleton
        self.fps, self.t0 = float(motion.fps), float(motion.t0)
        self.angles = np.asarray(motion.angles, dtype=float)
        self.n_frames: int | None = len(self.angles)
        if self.angles.ndim != 2 or self.angles.shape[1] != skeleton.n_dof:
            raise ValueError(f"motion frames must be (T, {skeleton.n_dof})")
        self.style, self.block = str(style), int(block)
        beats = np.asarray(beats, dtype=float)
        bib = np.asarray(beat_in_bar, dtype=int)
        if len(beats) < 2 or len(bib) != len(beats):
            raise ValueError("need at least two beats and one beat_in_bar per beat")
        self.meter = int(meter or bib.max())
        b = np.asarray(motion.beat, dtype=float)
        k = np.floor(b + 1e-6).astype(int)
        n = len(beats)
        ref = np.clip(k, 0, n - 1)
        self.beat_k = k
        self.beat_in_bar = (bib[ref] - 1 + (k - ref)) % self.meter + 1
        self.bar_phase = ((self.beat_in_bar - 1) + np.clip(b - k, 0.0, 1.0)) / self.meter
        kk = np.clip(k, 0, n - 2)
        ibi = beats[kk + 1] - beats[kk]
        self.bpm = 60.0 / ibi
        self.beat_time = beats[ref] + (k - ref) * ibi
        self.labels = np.asarray(motion.labels).astype(str)
        self._cache: tuple[int, tuple] | None = None

    @classmethod
    def from_song(cls, motion, song, model) -> MotionSource:
        """The frames of ``motion`` danced to ``song`` (a SongAnalysis) with ``model``."""
        meter = model.meters.get(song.style) or int(np.max(song.beat_in_bar))
        return cls(motion, model.skeleton(), song.beats, song.beat_in_bar, song.style, meter)

    def _block(self, b: int) -> tuple:
        if self._cache is None or self._cache[0] != b:
            from livedance.sinks.frames import fast_fk

            self._cache = (b, fast_fk(self.skeleton, self.angles[b * self.block:
                                                                 (b + 1) * self.block]))
        return self._cache[1]

    def frame(self, i: int) -> Frame:
        i = int(i)
        if not 0 <= i < len(self.angles):
            raise IndexError(f"frame {i} outside 0..{len(self.angles) - 1}")
        pos, world, local = self._block(i // self.block)
        r = i % self.block
        return Frame(i, self.t0 + i / self.fps, self.angles[i], pos[r], world[r], local[r],
                     str(self.labels[i]), float(self.motion.beat[i]), int(self.beat_in_bar[i]),
                     float(self.bar_phase[i]), self.meter, float(self.bpm[i]),
                     float(self.beat_time[i]), self.style, self.fps)

    def __len__(self) -> int:
        return len(self.angles)

    def __iter__(self):
        return (self.frame(i) for i in range(len(self.angles)))


class StreamSource:
    """Frames pushed by a producer (the live engine, in its own thread) for a :class:`Player`.

    The producer calls :meth:`put` with consecutive frames (index 0, 1, …; song time
    ``t0 + index / fps``) and :meth:`close` at the end, which fixes :attr:`n_frames`.
    :meth:`frame` waits up to ``wait`` s for a frame not produced yet; if it still is not there
    the newest frame is returned instead (counted in :attr:`held`): the player then sends
    frames as they come, late, rather than stalling on one.  The last ``keep`` frames are kept
    for recorders catching up (older requests get the oldest kept).
    """

    def __init__(self, skeleton, fps: float, t0: float = 0.0, keep: int = 600,
                 wait: float = 0.005):
        from collections import deque

        self.skeleton, self.fps, self.t0 = skeleton, float(fps), float(t0)
        self.n_frames: int | None = None
        self.wait, self.held = float(wait), 0
        self._frames: deque = deque(maxlen=int(keep))
        self._next = 0
        self._cond = threading.Condition()

    def put(self, frame: Frame) -> None:
        with self._cond:
            if self.n_frames is not None:
                raise ValueError("put() after close()")
            if frame.index != self._next:
                raise ValueError(f"frames must be consecutive: expected {self._next}, "
                                 f"got {frame.index}")
            self._frames.append(frame)
            self._next += 1
            self._cond.notify_all()

    def close(self) -> None:
        with self._cond:
            self.n_frames = self._next
            self._cond.notify_all()

    @property
    def produced(self) -> int:
        return self._next

    def frame(self, i: int) -> Frame:
        with self._cond:
            deadline = time.perf_counter() + self.wait
            while i >= self._next and self.n_frames is None:
                left = deadline - time.perf_counter()
                if left <= 0 and self._frames:
                    break
                self._cond.wait(left if left > 0 else self.wait)
            if not self._frames:
                raise IndexError("the stream ended without a frame")
            if i >= self._next:
                self.held += self.n_frames is None
                return self._frames[-1]
            first = self._frames[0].index
            return self._frames[max(0, i - first)]


# --------------------------------------------------------------------------------------------
# clocks
# --------------------------------------------------------------------------------------------
class WallClock:
    """Song time on the monotonic wall clock: ``start_s`` when :meth:`start` is called."""

    def __init__(self, start_s: float = 0.0):
        self.start_s = float(start_s)
        self._t0: float | None = None

    def start(self) -> WallClock:
        self._t0 = time.perf_counter()
        return self

    def time(self) -> float:
        if self._t0 is None:
            return self.start_s
        return self.start_s + (time.perf_counter() - self._t0)

    @property
    def finished(self) -> bool:
        return False

    def stop(self) -> None:
        pass

    def describe(self) -> str:
        return "wall clock"


class AudioClock:
    """Plays mono audio ``y`` at ``sr`` Hz through PortAudio; song time = ``start_s`` + the
    playback position of the sample reaching the speaker now.

    Every audio callback anchors the playback position (samples written so far) to the time
    PortAudio says that block reaches the DAC (bursts that prefill the buffers keep the anchor
    of their first block); between callbacks the position advances with the monotonic clock.
    The time never runs backwards nor past the audio written, so a device that stalls (as
    PulseAudio's ALSA plugin does for up to a second after opening) holds the dance back too.
    ``latency``: PortAudio's output latency (``"high"`` by default: fewer underruns on a busy
    machine, and the clock accounts for the latency anyway).  sounddevice is imported lazily
    (:func:`livedance.audio.live.sounddevice`).
    """

    def __init__(self, y: np.ndarray, sr: int, start_s: float = 0.0, device=None,
                 latency: str | float = "high"):
        self.y = np.ascontiguousarray(y, dtype=np.float32).reshape(-1)
        self.sr, self.start_s, self.device, self.latency = int(sr), float(start_s), device, latency
        self._pos = 0
        self._anchor: tuple[int, float] | None = None
        self._last = self.start_s
        self._done = threading.Event()
        self._stream = None
        self._delay = 0.0
        self._last_cb = 0.0
        self.underflows = 0
        self.channels = 1

    def _callback(self, outdata, frames, time_info, status) -> None:
        if status and status.output_underflow:
            self.underflows += 1
        pos = self._pos
        n = max(0, min(frames, len(self.y) - pos))
        outdata[:n] = self.y[pos:pos + n, None]
        outdata[n:] = 0.0
        dac, now = time_info.outputBufferDacTime, time_info.currentTime
        delay = dac - now if dac > 0 and now > 0 and 0.0 <= dac - now < 1.0 else self._delay
        t = time.perf_counter()
        # a burst of callbacks (PortAudio prefilling its buffers) does not say when these
        # blocks will be heard: keep the anchor of the first block of the burst
        if self._anchor is None or t - self._last_cb >= 0.5 * frames / self.sr:
            self._anchor = (pos, t + delay)
        self._last_cb = t
        self._pos = pos + n
        if n < frames:
            self._done.set()
            import sounddevice as sd

            raise sd.CallbackStop

    def start(self) -> AudioClock:
        from livedance.audio.live import sounddevice

        try:
            sd = sounddevice()
        except LivedanceError as exc:
            raise LivedanceError(f"{exc} (or use --no-audio)") from exc
        try:
            info = sd.query_devices(self.device, "output")
            self.channels = max(1, min(2, int(info["max_output_channels"])))
            self._stream = sd.OutputStream(
                samplerate=self.sr, channels=self.channels, dtype="float32", device=self.device,
                latency=self.latency, callback=self._callback)
            self._delay = float(self._stream.latency)
            self._stream.start()
        except Exception as exc:  # PortAudio errors are not a stable exception class
            self._stream = None
            dev = self.device if self.device is not None else "(default)"
            raise LivedanceError(f"cannot open audio output {dev} at {self.sr} Hz: "
                                 f"{str(exc).splitlines()[0] if str(exc) else exc}; "
                                 "use --no-audio to play on the wall clock") from exc
        return self

    def time(self) -> float:
        a = self._anchor
        if a is None:
            return self.start_s - self._delay
        pos, at = a
        t = self.start_s + pos / self.sr + (time.perf_counter() - at)
        t = min(t, self.start_s + self._pos / self.sr)
        self._last = max(self._last, t)
        return self._last

    @property
    def finished(self) -> bool:
        """The audio has run out and its last sample has been played."""
        return self._done.is_set() and self.time() >= self.start_s + self._pos / self.sr - 1e-3

    def stop(self) -> None:
        if self._stream is not None:
            try:
                self._stream.abort()
                self._stream.close()
            finally:
                self._stream = None

    def describe(self) -> str:
        return f"audio ({self.sr} Hz, {self._delay * 1000:.0f} ms output latency)"


# --------------------------------------------------------------------------------------------
# the player
# --------------------------------------------------------------------------------------------
@dataclass
class PlayStats:
    """``sent``: frames sent to the real-time sinks; ``dropped``: frames skipped because the
    player was late; ``max_late``: the largest lateness (s) of a sent frame; ``seconds``: wall
    time of the playback; ``stopped``: why it ended (``"end"``, ``"interrupted"``, a sink's
    stop request ``"sink"``, ``"stop"`` from the caller's event, ``"audio"`` ran out)."""

    sent: int = 0
    dropped: int = 0
    max_late: float = 0.0
    seconds: float = 0.0
    first: int | None = None
    last: int | None = None
    stopped: str = "end"


class Player:
    """Plays ``source`` through ``sinks`` on ``clock`` (default :class:`WallClock` from the
    source's ``t0``).  :meth:`run` opens the sinks, sends each frame when it is due, and closes
    them; Ctrl-C (KeyboardInterrupt) or a sink's :class:`StopPlayback` end it cleanly (a BVH
    recorder keeps what was played), any other error aborts the sinks and propagates.
    """

    def __init__(self, source: FrameSource, sinks: list[Sink], clock=None):
        self.source, self.sinks = source, list(sinks)
        self.clock = clock if clock is not None else WallClock(source.t0)
        self.stats = PlayStats()

    def run(self, max_frames: int | None = None, stop: threading.Event | None = None
            ) -> PlayStats:
        src, st = self.source, PlayStats()
        self.stats = st
        fps, t0 = float(src.fps), float(src.t0)
        every = [s for s in self.sinks if s.every_frame]
        w0 = time.perf_counter()
        with ExitStack() as stack:
            for s in self.sinks:
                stack.enter_context(s)
            self.clock.start()
            stack.callback(self.clock.stop)
            nxt = 0
            try:
                while True:
                    n = src.n_frames  # a live source learns its length when it ends
                    if n is not None and nxt >= n:
                        break
                    if stop is not None and stop.is_set():
                        st.stopped = "stop"
                        break
                    if max_frames is not None and st.sent >= max_frames:
                        break
                    t = self.clock.time()
                    due = int(np.floor((t - t0) * fps + 1e-6))
                    if due < nxt:
                        if self.clock.finished:
                            st.stopped = "audio"
                            break
                        wait = t0 + nxt / fps - t
                        time.sleep(min(max(wait, 0.0), 0.05))
                        continue
                    if n is not None:
                        due = min(due, n - 1)
                    f = src.frame(due)
                    if f.index < due:  # a live source behind the clock: send what is new
                        if f.index < nxt:
                            continue  # nothing new yet (the source waited a little)
                        due = f.index
                    for j in range(nxt, due):  # late: recorders catch up, the rest skip
                        if every:
                            fj = src.frame(j)
                            for s in every:
                                s.send(fj)
                    st.dropped += due - nxt
                    for s in self.sinks:
                        s.send(f)
                    st.max_late = max(st.max_late, t - (t0 + due / fps))
                    st.sent += 1
                    st.first = due if st.first is None else st.first
                    st.last = due
                    nxt = due + 1
            except KeyboardInterrupt:
                st.stopped = "interrupted"
            except StopPlayback:
                st.stopped = "sink"
        st.seconds = time.perf_counter() - w0
        return st
