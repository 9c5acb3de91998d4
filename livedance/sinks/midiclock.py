"""MIDI clock locked to the tracked beats, on a virtual MIDI output port (mido + python-rtmidi).

MIDI beat clock is a stream of one-byte *Timing Clock* messages (``0xF8``), 24 per quarter
note, with *Start* (``0xFA``), *Continue* (``0xFB``), *Stop* (``0xFC``) and *Song Position
Pointer* (``0xF2``, the position in MIDI beats — sixteenth notes, 6 clocks each — while
stopped).  A DAW, a drum machine or a VJ tool set to external MIDI sync follows it.

:class:`MidiClockSink` runs its own thread: every frame re-anchors the beat position it shows
(``frame.beat``, the dance clock, which never jumps and follows the tracked beats) at the
frame's due time, at its tempo, and the thread sends clock ``n`` when the beat position
``n / 24`` is due, sleeping on the monotonic clock in between.  So clock ``24 k`` goes out when
beat ``k`` is heard, and the ticks between two beats are spaced by the tempo of that moment.

Transport: when beats start being followed (a section's music), the clocks start at once and
*Start* goes out just before the clock of the first downbeat (after a *Song Position Pointer*
and *Continue* instead, when that downbeat is not at position 0: ``position="song"`` counts
sixteenths from the song's first beat — a ``livedance play --start 30`` puts the DAW 30 s into
the song; ``"section"`` starts every piece at 0).  When the beats stop (the dancer stands, a
pause between pieces) the clocks stop and *Stop* then the *Song Position Pointer* of where it
stopped are sent.  A pointer past 16383 sixteenths (the 14-bit limit: 34 min at 120 BPM) is
sent as 16383.
"""

from __future__ import annotations

import math
import threading
import time

from livedance.errors import LivedanceError
from livedance.frames import Frame
from livedance.sinks.base import Sink
from livedance.sinks.timing import wall_to_monotonic

__all__ = ["MidiClockSink", "open_virtual_output"]

TICKS_PER_BEAT = 24
MAX_SPP = 16383


def open_virtual_output(name: str):
    """A virtual MIDI output port ``name`` (ALSA sequencer through python-rtmidi), or a
    one-line :class:`LivedanceError` saying why not."""
    if not isinstance(name, str) or not name.strip() or len(name) > 64:
        raise LivedanceError(f"--midi {name!r}: give a port name (1..64 characters)")
    try:
        import mido  # optional backend: imported where MIDI is asked for
    except ImportError as exc:  # pragma: no cover - a dependency
        raise LivedanceError(f"--midi: mido is not installed ({exc})") from None
    try:
        return mido.open_output(name, virtual=True)
    except (OSError, RuntimeError, ImportError) as exc:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        import os

        hint = "" if os.path.exists("/dev/snd/seq") else \
            " (no ALSA sequencer: /dev/snd/seq is missing; load the snd-seq kernel module)"
        raise LivedanceError(f"--midi {name}: cannot create a virtual MIDI port: {why}{hint}") \
            from None


class MidiClockSink(Sink):
    """MIDI clock, transport and song position from the frames' beats.

    Parameters
    ----------
    name : str
        The virtual output port's name (what a DAW lists as the MIDI input).
    port : object, optional
        Anything with ``send(mido.Message)`` (a mido port) instead of a new virtual port.
    position : {"song", "section"}
        What the song position counts from: the song's first beat (the frames' beat index),
        or each run of beats (every piece starts at 0).
    record : bool
        Keep ``sent``: ``(time.monotonic(), message type, value)`` of every message.

    ``ticks`` counts clocks sent; ``late`` the clocks sent more than 2 ms after they were due.
    """

    name = "midi"

    def __init__(self, name: str = "livedance", port=None, position: str = "song",
                 record: bool = False):
        if position not in ("song", "section"):
            raise ValueError("position must be 'song' or 'section'")
        self.port_name = name
        self.port = port if port is not None else open_virtual_output(name)
        self._own_port = port is None
        import mido  # with the port: mido is there

        self._msg = {t: mido.Message(t) for t in ("clock", "start", "stop", "continue")}
        self._songpos = lambda pos: mido.Message("songpos", pos=pos)
        self.position, self.record = position, bool(record)
        self.sent: list[tuple[float, str, int]] = []
        self.ticks = self.late = 0
        self._cond = threading.Condition()
        self._plan: tuple[float, float, float] | None = None  # (monotonic, beat, beats/s)
        self._next = 0  # the next clock to send (beat position next / 24)
        self._start: tuple[int, int] | None = None  # (clock index, song position) to start at
        self._origin = 0
        self._stop = False  # a Stop is to be sent
        self._closed = False
        self._thread: threading.Thread | None = None

    def describe(self) -> str:
        return f"MIDI clock '{self.port_name}'"

    # ------------------------------------------------------------------------------------
    def open(self) -> MidiClockSink:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="livedance-midi-clock",
                                            daemon=True)
            self._thread.start()
        return self

    def send(self, frame: Frame) -> None:
        wall = frame.wall_time
        m = wall_to_monotonic(wall) if math.isfinite(wall) else time.monotonic()
        with self._cond:
            if not frame.has_beat:
                if self._plan is not None:
                    self._plan, self._stop = None, True
                    self._cond.notify()
                return
            rate = frame.bpm / 60.0
            if self._plan is None:  # a new run of beats: clocks from now, Start on a downbeat
                b = frame.beat
                self._next = int(math.ceil(b * TICKS_PER_BEAT - 1e-6))
                k = int(math.floor(b + 1e-6))
                meter = max(1, int(frame.meter))
                bib = min(max(1, int(frame.beat_in_bar)), meter)
                at_down = bib == 1 and (b - k) * TICKS_PER_BEAT < 0.5
                kd = k if at_down else k + meter - bib + 1
                self._origin = 0 if self.position == "song" else kd
                self._start = (kd * TICKS_PER_BEAT, min(MAX_SPP, max(0, 4 * (kd - self._origin))))
            self._plan = (m, float(frame.beat), rate)
            self._cond.notify()

    def close(self) -> None:
        with self._cond:
            if self._plan is not None:
                self._plan, self._stop = None, True
            self._closed = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        else:
            self._flush_stop()
        if self._own_port:
            try:
                self.port.close()
            except Exception:  # noqa: BLE001 - closing a port must not fail the show
                pass

    # ------------------------------------------------------------------------------------
    def _out(self, kind: str, value: int = 0) -> None:
        msg = self._songpos(value) if kind == "songpos" else self._msg[kind]
        self.port.send(msg)
        if self.record:
            self.sent.append((time.monotonic(), kind, value))

    def _flush_stop(self) -> None:
        """Send Stop and the position reached (called with the lock held)."""
        if not self._stop:
            return
        self._stop = False
        if self._start is None:  # it had started: say where it stopped
            pos = (self._next - self._origin * TICKS_PER_BEAT) // 6
            self._out("stop")
            self._out("songpos", min(MAX_SPP, max(0, pos)))
        self._start = None

    def _run(self) -> None:
        c = self._cond
        while True:
            with c:
                if self._stop:
                    self._flush_stop()
                if self._closed:
                    return
                if self._plan is None:
                    c.wait(0.1)
                    continue
                m0, b0, rate = self._plan
                n = self._next
                due = m0 + (n / TICKS_PER_BEAT - b0) / rate
                wait = due - time.monotonic()
                if wait > 0.003:  # re-planned by the next frame, or woken close to it
                    c.wait(wait - 0.002)
                    continue
            if wait > 0:
                time.sleep(wait)  # the last ~2 ms: a plain sleep is the most precise
            with c:
                if self._plan is None or self._next != n:
                    continue  # stopped meanwhile
                st = self._start
                if st is not None and n >= st[0]:
                    if st[1] == 0:
                        self._out("start")
                    else:
                        self._out("songpos", st[1])
                        self._out("continue")
                    self._start = None
                self._out("clock", n)
                self.ticks += 1
                if time.monotonic() - due > 0.002:
                    self.late += 1
                self._next = n + 1
