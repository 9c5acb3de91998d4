"""Real-time playback: a :class:`~livedance.frames.FrameSource` feeds a :class:`Player` that
owns the clock and the sinks.

The source gives the frame of any output index (:class:`~livedance.frames.MotionSource` for a
whole offline motion, :class:`~livedance.live.source.EngineSource` for the live engine).  The
player asks its clock what song time it is — :class:`AudioClock` follows the sound card's
playback position (the sample being heard now), :class:`WallClock` the monotonic wall clock,
:class:`InputClock` a live input's converter timeline (the frames follow the room by the
input's latency) — and sends the frame due at that time to every sink, stamped with the
wall-clock time its song time is heard (``wall_time``) and how long after that it was sent
(``lag``).  When the machine is late it skips to the
due frame (counted in ``dropped``) rather than drifting behind the music, and that frame
carries the skipped frames' events (a beat, a figure start), so no sink misses one; recording
sinks (``every_frame``) still receive the skipped frames, so a BVH take has every frame.

A sink whose sends fail (an unreachable OSC host, a full disk under a BVH take) is named once,
with the error, in a :class:`~livedance.errors.LivedanceWarning`, and the show goes on with the
others; when no sink can deliver anything for a second of frames, the player stops with a
one-line :class:`~livedance.errors.LivedanceError`.  A sink that fails to close (a take that
cannot be written) does not keep the others from closing: its error is in
:attr:`PlayStats.failures`.
"""

from __future__ import annotations

import math
import threading
import time
import warnings
from contextlib import ExitStack
from dataclasses import dataclass, field, replace

import numpy as np

from livedance.audio.live import InputTimeline, sounddevice
from livedance.errors import LivedanceError, LivedanceWarning, one_line
from livedance.frames import Event, FrameSource, StopPlayback
from livedance.sinks.base import Sink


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


class InputClock:
    """Song time of a live input's frames, on the converter's timeline.

    Stream time ``t`` reached the converter at ``timeline.wall_of(t)``
    (:class:`~livedance.audio.live.InputTimeline`, from PortAudio's ADC time of each block);
    the room heard it ``offset`` s before that (``--latency-offset``: what PortAudio cannot
    see, such as a microphone across the hall, or a receiver's own delay), so
    :meth:`wall_of` is ``timeline.wall_of(t) - offset``.  Its frame can only be sent once the
    block is in and analysed: :meth:`time` is the song time heard :attr:`lag` s ago, with
    ``lag = latency + margin + offset`` (at least 0) where ``latency`` is the high percentile
    (``q``) of the input latency PortAudio reports over the last ``window`` blocks (its first
    sample at the converter → its callback) and ``margin`` the time allowed to analyse it.
    ``lag`` grows at once when the input gets later (else the frames would not be there) and
    shrinks by at most ``slew`` s per s (the frames do not jump ahead; PulseAudio's first
    blocks are reported a few hundred ms late: measured on a GTZAN clip over 256 blocks at
    20 ms/s, 470 ms at the start and back to 69 ms only 20 s later).  The time never runs
    backwards.  A block later than that (a stall) holds its frames back until it is in: the
    beats do not wait for frames (:class:`~livedance.sinks.osc.OscSink` sends them on a timer).

    Parameters
    ----------
    timeline : InputTimeline
        The live input's.
    offset : float
        Seconds the room hears the music before the input's converter does (positive: the
        beats go out earlier).
    margin : float
        Seconds allowed for a block's analysis after its callback.
    q : float
        Percentile of the reported input latency that the frames wait for.
    window : int
        Blocks over which that percentile is taken.
    slew : float
        Largest rate at which :attr:`lag` shrinks, s per s.
    """

    def __init__(self, timeline: InputTimeline, offset: float = 0.0, margin: float = 0.025,
                 q: float = 90.0, window: int = 64, slew: float = 0.05):
        self.timeline, self.offset, self.margin = timeline, float(offset), float(margin)
        self.q, self.slew, self.window = float(q), float(slew), int(window)
        self.lag = float("nan")
        self._last = -math.inf
        self._t_prev: float | None = None
        self._n_seen = -1
        self._need = 0.0

    def _needed(self) -> float:
        tl = self.timeline
        if tl.blocks != self._n_seen:  # a percentile per block, not per call
            self._n_seen = tl.blocks
            self._need = max(0.0, tl.latency(self.q, self.window) + self.margin + self.offset)
        return self._need

    def start(self) -> InputClock:
        self._t_prev = None
        self._last = -math.inf
        self.lag = float("nan")
        return self

    def time(self) -> float:
        tl = self.timeline
        if not math.isfinite(tl.base):
            return self._last if math.isfinite(self._last) else -1.0
        now = time.time()
        need = self._needed()
        if not math.isfinite(self.lag) or need >= self.lag:
            self.lag = need
        elif self._t_prev is not None:
            self.lag = max(need, self.lag - self.slew * max(0.0, now - self._t_prev))
        self._t_prev = now
        t = now - (tl.base - self.offset) - self.lag
        self._last = max(self._last, t)
        return self._last

    def wall_of(self, t: float) -> float:
        """Wall-clock time (``time.time()`` s) at which the room heard stream time ``t``."""
        return self.timeline.wall_of(t) - self.offset

    @property
    def finished(self) -> bool:
        return False

    def stop(self) -> None:
        pass

    def describe(self) -> str:
        lat = self.timeline.latency()
        how = "reported" if self.timeline.reported else "assumed: no ADC time from PortAudio"
        off = f", {self.offset * 1000:+.0f} ms offset" if self.offset else ""
        return (f"input clock ({lat * 1000:.0f} ms input latency {how}{off})"
                if math.isfinite(lat) else "input clock")


# --------------------------------------------------------------------------------------------
# the player
# --------------------------------------------------------------------------------------------
@dataclass
class PlayStats:
    """``sent``: frames sent to the real-time sinks; ``dropped``: frames skipped because the
    player was late; ``max_late``: the largest lateness (s) of a sent frame; ``seconds``: wall
    time of the playback; ``stopped``: why it ended (``"end"``, ``"interrupted"``, a sink's
    stop request ``"sink"``, ``"stop"`` from the caller's event, ``"audio"`` ran out);
    ``failures``: one line per sink that could not close (its output is lost)."""

    sent: int = 0
    dropped: int = 0
    max_late: float = 0.0
    seconds: float = 0.0
    first: int | None = None
    last: int | None = None
    stopped: str = "end"
    failures: list = field(default_factory=list)

    @property
    def span_frames(self) -> int:
        """Frames of the dance from the first to the last one played (0 if none)."""
        return 0 if self.first is None else int(self.last - self.first + 1)


def send_failures(sink) -> tuple[int, int, BaseException | str | None]:
    """``(delivered, failed, last error)`` of a sink that counts its sends (OSC and VMC count
    ``sent``/``errors``, a recorder has ``failed``); ``(0, 0, None)`` for one that does not."""
    failed = getattr(sink, "failed", None)
    if failed is not None:
        return getattr(sink, "frames", 0), 1, failed
    errors = int(getattr(sink, "errors", 0) or 0)
    return int(getattr(sink, "sent", 0) or 0), errors, getattr(sink, "last_error", None)


def _drain(src, start: int, every: list) -> None:
    """Give the recorders every frame the source still has from ``start`` (the end of a take
    is kept even when the clock ran past the end of a live source)."""
    j = start
    while every:
        try:
            f = src.frame(j)
        except (StopPlayback, IndexError):
            return
        for s in every:
            s.send(f)
        j += 1


def _describe(sink) -> str:
    d = getattr(sink, "describe", None)
    return d() if callable(d) else type(sink).__name__


class _Guarded:
    """Opens a sink and closes it like its own ``__exit__``, but a failed close is recorded in
    ``failures`` instead of aborting the sinks still to be closed."""

    def __init__(self, sink: Sink, failures: list):
        self.sink, self.failures = sink, failures

    def __enter__(self):
        return self.sink.__enter__()

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            self.sink.__exit__(exc_type, exc, tb)
        except (LivedanceError, OSError) as err:
            if exc_type is not None and not issubclass(exc_type, (KeyboardInterrupt,
                                                                   StopPlayback)):
                raise
            self.failures.append(one_line(str(err)))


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
        self._warned: set[int] = set()

    def _check_delivery(self, st: PlayStats, fps: float) -> None:
        """Warn once per sink whose sends fail; raise when no sink can deliver anything."""
        counted = []
        for s in self.sinks:
            ok, bad, err = send_failures(s)
            if bad and id(s) not in self._warned:
                self._warned.add(id(s))
                warnings.warn(f"{_describe(s)}: sends fail ({err}); the show goes on"
                              + (" with the other sinks" if len(self.sinks) > 1 else ""),
                              LivedanceWarning, stacklevel=3)
            if getattr(s, "name", "") != "status":
                counted.append((s, ok, bad, err))
        if counted and st.sent >= max(1, int(fps)) and all(ok == 0 and bad for _, ok, bad, _
                                                            in counted):
            what = "; ".join(f"{_describe(s)}: {err}" for s, _, _, err in counted)
            raise LivedanceError(f"nothing can be delivered ({what})")

    def run(self, max_frames: int | None = None, stop: threading.Event | None = None
            ) -> PlayStats:
        src, st = self.source, PlayStats()
        self.stats = st
        fps, t0 = float(src.fps), float(src.t0)
        every = [s for s in self.sinks if s.every_frame]
        heard = getattr(self.clock, "wall_of", None)  # the clock knows when the room heard it
        w0 = time.perf_counter()
        with ExitStack() as stack:
            for s in self.sinks:
                stack.enter_context(_Guarded(s, st.failures))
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
                    # the skipped frames first, in order: a live source keeps only its last
                    # frames, and a machine far behind would otherwise ask it for frames it
                    # made and dropped while making the due one
                    skipped = []
                    try:
                        for j in range(nxt, due):
                            skipped.append(src.frame(j))
                        f = src.frame(due)
                    except StopPlayback:  # a live source ended before the clock's frame
                        for fj in skipped:
                            for s in every:
                                s.send(fj)
                        _drain(src, nxt + len(skipped), every)
                        raise
                    for fj in skipped:  # late: recorders catch up, the rest skip
                        for s in every:
                            s.send(fj)
                    if skipped and st.first is not None:  # the first frame starts the stream
                        f = f.carrying(skipped)
                        f.events += (Event("dropped_frames", f.time_s, {
                            "count": len(skipped), "first": nxt,
                            "total": st.dropped + len(skipped)}),)
                    st.dropped += due - nxt
                    now = time.time()
                    wall = heard(f.time_s) if heard is not None else now - (t - f.time_s)
                    f = replace(f, wall_time=wall, lag=now - wall)
                    for s in self.sinks:
                        s.send(f)
                    st.max_late = max(st.max_late, t - (t0 + due / fps))
                    st.sent += 1
                    st.first = due if st.first is None else st.first
                    st.last = due
                    nxt = due + 1
                    self._check_delivery(st, fps)
            except KeyboardInterrupt:
                st.stopped = "interrupted"
            except StopPlayback:
                st.stopped = "sink"
        st.seconds = time.perf_counter() - w0
        return st
