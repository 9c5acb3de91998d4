"""Ableton Link: livedance as a peer of the Link session — leading it, or following it.

Link (Ableton's open-source tempo-sync protocol, on the local network by UDP multicast) keeps a
shared *timeline* — tempo and beat position against the host clock — for every peer of a
session; each peer reads its own beat and its *phase* within a *quantum* (here the meter, so
phase 0 is a bar line).  The binding is LinkPython-extern (module ``link``, the complete Link
API with time arguments: ``setTempo(bpm, at)``, ``forceBeatAtTime(beat, at, quantum)``,
``beatAtTime``, ``timeAtBeat``; wheels for Linux).  aalink, the other maintained binding, is
built around an asyncio event loop and only sets the beat "now", so frames due at a known
time could not be placed exactly.

* :class:`LinkSink` (``--link``) leads: every frame sets the session tempo to the tracked
  tempo at the frame's due time and pulls the session's bar phase onto the dance clock's
  (``frame.bar_phase``).  The pull is eased: it never moves the timeline by more than the
  dancer's own correction at that frame (how far its place in the bar moved past its own
  prediction: the dance clock's easing onto the tracked beats, or whole beats when the tracker
  moves its bar line) — so the session moves exactly as the dancer does, and a second peer
  sees no jump the dancer does not make.  The first frame of a run of beats (after
  a pause) places the timeline at once, and so does the first frame after the session moved
  under livedance (a peer joined and the session's timeline won, or a peer forced the beat):
  ``relocks`` counts those.  With start/stop sync the session plays while beats
  are followed.
* :class:`LinkFollow` (``--link-follow``, ``livedance live``) follows: the session's beats
  replace the tracker's in the engine (:meth:`LinkFollow.beats`, called at every block), so the
  dancer dances on the DJ software's tempo and bar lines; as a sink it learns when the frames'
  stream times are heard, which maps the session's beats onto the stream.

The host clock Link uses (``Clock.micros()``, CLOCK_MONOTONIC_RAW on Linux) is sampled against
``time.time()`` once a second (:class:`LinkClock`).
"""

from __future__ import annotations

import math
import time

import link

from livedance.audio.beats import BeatEvent
from livedance.frames import Frame
from livedance.sinks.base import Sink

__all__ = ["LinkClock", "LinkFollow", "LinkSink", "wrap"]


def wrap(x: float, q: float) -> float:
    """``x`` modulo ``q`` into ``[-q/2, q/2)``."""
    return (x + 0.5 * q) % q - 0.5 * q


class LinkClock:
    """Link's host clock (µs) against the wall clock (``time.time()`` s)."""

    RESAMPLE_S = 1.0

    def __init__(self, session: link.Link):
        self.session = session
        self._offset = 0.0
        self._at = -math.inf

    def offset(self) -> float:
        """``link seconds - time.time()``, re-sampled once a second (the tightest of 3)."""
        now = time.monotonic()
        if now - self._at >= self.RESAMPLE_S:
            best = None
            clk = self.session.clock()
            for _ in range(3):
                a = time.time()
                m = clk.micros()
                b = time.time()
                if best is None or b - a < best[0]:
                    best = (b - a, m / 1e6 - 0.5 * (a + b))
            self._offset, self._at = best[1], now
        return self._offset

    def micros(self, wall: float) -> int:
        """Link host time (µs) of wall-clock time ``wall`` (s)."""
        return int(round((wall + self.offset()) * 1e6))

    def wall(self, micros: float) -> float:
        """Wall-clock time (s) of Link host time ``micros``."""
        return micros / 1e6 - self.offset()


class LinkSink(Sink):
    """Lead the Link session with the frames' tempo and bar phase (see the module docstring).

    Parameters
    ----------
    quantum : float, optional
        Beats per Link quantum (default: each frame's meter).
    start_stop : bool
        Use Link's start/stop sync: the session plays while beats are followed.
    min_step : float
        Beats the timeline may always be pulled by per frame (timing noise; 0.001 beat is
        0.5 ms at 120 BPM).
    session : link.Link, optional
        An existing session object (enabled on :meth:`open`).

    Records ``corrections`` (the pull applied per frame, beats), ``limits`` (the largest pull
    allowed then: ``inf`` where the timeline was placed at once), ``relocks`` and ``peers``
    (the last peer count seen).
    """

    name = "link"

    def __init__(self, quantum: float | None = None, start_stop: bool = True,
                 min_step: float = 1e-3, session: link.Link | None = None):
        self.quantum = None if quantum is None else float(quantum)
        self.start_stop, self.min_step = bool(start_stop), float(min_step)
        self.session = session if session is not None else link.Link(120.0)
        self.clock = LinkClock(self.session)
        self.corrections: list[float] = []
        self.limits: list[float] = []  # the largest pull allowed at each (inf: placed at once)
        self.peers = 0
        self._prev: Frame | None = None
        self._locked = False
        self._expect: tuple[int, float, float] | None = None  # (at µs, beat, bpm) committed
        self.relocks = 0

    def describe(self) -> str:
        return "Ableton Link (leading)"

    def open(self) -> LinkSink:
        self.session.startStopSyncEnabled = self.start_stop
        self.session.enabled = True
        return self

    def own_correction(self, frame: Frame, q: float) -> float:
        """How far the dancer's place in the bar moved past its own prediction since the last
        frame (beats): the largest pull the timeline may take now.  That is the dance clock's
        easing onto the tracked beats, and a whole number of beats when the tracker moves its
        bar line (before a dance starts its bar positions can still change)."""
        p = self._prev
        if p is None or not p.has_beat:
            return math.inf
        dt = frame.time_s - p.time_s
        now = frame.bar_phase * frame.meter
        then = p.bar_phase * p.meter + p.bpm / 60.0 * dt
        return abs(wrap(now - then, q))

    def send(self, frame: Frame) -> None:
        s = self.session
        wall = frame.wall_time if math.isfinite(frame.wall_time) else time.time()
        at = self.clock.micros(wall)
        if not frame.has_beat:
            if self._locked and self.start_stop:
                st = s.captureAppSessionState()
                st.setIsPlaying(False, at)
                s.commitAppSessionState(st)
            self._locked, self._prev, self._expect = False, None, None
            return
        q = self.quantum or float(max(1, frame.meter))
        target = (frame.bar_phase * frame.meter) % q  # the dance clock's place in the quantum
        st = s.captureAppSessionState()
        if self._locked and self._expect is not None:
            at0, b0, bpm0 = self._expect
            moved = st.beatAtTime(at, q) - (b0 + bpm0 / 60.0 * (at - at0) / 1e6)
            if abs(moved) > 0.02:  # the session moved under us (a peer joined, or forced it)
                self._locked = False
                self.relocks += 1
        if abs(st.tempo() - frame.bpm) > 1e-6:
            st.setTempo(float(frame.bpm), at)  # keeps the beat at `at`
        lb = st.beatAtTime(at, q)
        err = wrap(target - lb % q, q)
        lim = math.inf
        if not self._locked:
            c = err
            if self.start_stop:
                st.setIsPlaying(True, at)
            self._locked = True
        else:
            lim = max(self.own_correction(frame, q), self.min_step)
            c = min(max(err, -lim), lim)
        if abs(c) > 1e-9:
            st.forceBeatAtTime(lb + c, at, q)
        s.commitAppSessionState(st)
        self._expect = (at, lb + c, float(frame.bpm))
        self.corrections.append(c)
        self.limits.append(lim)
        self.peers = s.numPeers()
        self._prev = frame

    def close(self) -> None:
        if self._locked and self.start_stop:
            st = self.session.captureAppSessionState()
            st.setIsPlaying(False, self.clock.micros(time.time()))
            self.session.commitAppSessionState(st)
        self._locked = False
        self.session.enabled = False


class LinkFollow(Sink):
    """Follow the Link session: its beats, mapped onto the stream, replace the tracker's.

    Parameters
    ----------
    read_ahead : float
        Seconds the engine's analysis runs ahead of what is heard: with read-ahead the
        session's beats are handed on from the first frame played (which maps stream time onto
        the wall clock); without (a live input) the stream time analysed is now.
    quantum : float, optional
        Beats per bar read from the session (default: the engine's meter at each call).
    session : link.Link, optional

    :meth:`beats` (called by the engine at every block) returns the session's beats since the
    last call as :class:`~livedance.audio.beats.BeatEvent` s; :meth:`send` (the player's
    frames) keeps the mapping from stream time to wall-clock time exact.
    """

    name = "link-follow"

    def __init__(self, read_ahead: float = 0.0, quantum: float | None = None,
                 session: link.Link | None = None):
        self.read_ahead = float(read_ahead)
        self.quantum = None if quantum is None else float(quantum)
        self.session = session if session is not None else link.Link(120.0)
        self.clock = LinkClock(self.session)
        self._wall0: float | None = None  # wall-clock time of stream time 0
        self._last: float | None = None  # the last session beat handed on
        self._last_t = -math.inf  # and its stream time
        self.followed = 0

    def describe(self) -> str:
        return "Ableton Link (following)"

    def open(self) -> LinkFollow:
        self.session.enabled = True
        return self

    def send(self, frame: Frame) -> None:
        if math.isfinite(frame.wall_time):
            self._wall0 = frame.wall_time - frame.time_s

    def close(self) -> None:
        self.session.enabled = False

    def beats(self, now: float, music: bool, meter: int) -> list[BeatEvent]:
        """The session's beats up to stream time ``now`` (s) not handed on yet, while the
        music plays (``music``); ``meter``: beats per bar when no quantum is set."""
        if not self.session.enabled:
            self.session.enabled = True
        if self._wall0 is None:
            if self.read_ahead > 0:  # read ahead before playing: unknown until a frame is sent
                return []
            self._wall0 = time.time() - now  # a live input: what is analysed now is heard now
        q = self.quantum or float(max(1, meter))
        st = self.session.captureAppSessionState()
        at = self.clock.micros(self._wall0 + now)
        b_now = st.beatAtTime(at, q)
        out: list[BeatEvent] = []
        if not music:
            self._last = math.floor(b_now)
            return out
        # the beats since the last call; at most those of the read-ahead and 8 more (when the
        # mapping became known, or after a pause)
        back = math.floor(b_now) - 8 - int(self.read_ahead * st.tempo() / 60.0)
        first = back if self._last is None else max(self._last + 1, back)
        bpm = float(st.tempo())
        for n in range(int(first), int(math.floor(b_now)) + 1):
            t = self.clock.wall(st.timeAtBeat(float(n), q)) - self._wall0
            if t > now + 1e-6:
                break
            if t < 0:
                continue
            self._last = n
            if t <= self._last_t + 0.1 * 60.0 / bpm:
                continue  # the mapping moved: never a beat out of order
            out.append(BeatEvent(t, int(n % q) + 1, bpm, int(q)))
            self._last_t = t
        self.followed += len(out)
        return out
