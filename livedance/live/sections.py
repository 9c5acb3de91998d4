"""The live stream cut into sections of music: between silences, and where music has a beat.

The RMS level of every :attr:`LevelGate.HOP` samples decides first: a section opens at the first
hop louder than ``silence_db`` and ends once the level has stayed below it for ``gap_seconds``
(a pause, the next track of a set).  Hops are counted from the stream's start, so a section's
times never depend on how the stream was cut into blocks.

The music gate (:class:`livedance.audio.musicgate.MusicGate`) then says, every 0.1 s, whether
what is heard is music with a beat (:meth:`LevelGate.apply_music`): a section is danced only
from the time the gate opened in it (:attr:`Section.music_from`); when the gate closes the
section ends once it has stayed closed ``close_hold`` s (speech, applause or room noise after
the music; not a cut between tracks), and when it opens again a new section starts.  A loud
section in which the gate opens late (speech, then the music without a pause) is ended there
and a new section starts with the music.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from livedance.frames import Event
from livedance.history import History, Record
from livedance.stream import Stage

__all__ = ["LevelGate", "Section"]


@dataclass
class Section:
    """A stretch of music between silences.

    Attributes
    ----------
    start : float
        Time of its first loud hop, s.
    quiet_from, end : float
        Where the silence after it began, and when it had lasted ``gap_seconds`` (s; ``inf``
        while the music goes on).
    style, confidence : str, float
        Its style once decided, and the classifier's confidence.
    checks : int
        Style windows done.
    votes, candidate : int, str
        Consecutive confident votes for ``candidate``, another style.
    music_from : float
        When the music gate opened in it, s (``inf`` until then): it is danced from there.
    provisional : bool
        Its style is the provisional one of its first beats (the full window has not judged).
    origin : float
        Where the analysis (tracker, features) started afresh for it, s (a pause before it).
    tried : bool
        Its provisional style has been tried (with a given style: its first beats' octave).
    octave_at : float
        When the octave its style is danced in is next reviewed, s
        (:mod:`livedance.live.octave`; also at every style decision).
    heard_from : float
        When its music began, s: its start, or for a section the music gate started,
        ``open_lag`` before the gate opened (the provisional style hears the beats from there).
    styled : list of (float, str)
        ``(stream time s, style)`` of its style decisions (:meth:`note_style`); those no frame
        still to be built can show are forgotten (:meth:`forget_styles`).
    """

    start: float
    quiet_from: float = math.inf
    end: float = math.inf
    style: str = ""
    confidence: float = 0.0
    checks: int = 0
    votes: int = 0
    candidate: str = ""
    music_from: float = math.inf
    provisional: bool = False
    origin: float = 0.0
    tried: bool = False
    octave_at: float = math.inf
    heard_from: float = -math.inf
    styled: list = field(default_factory=list)

    def __post_init__(self):
        if not math.isfinite(self.heard_from):
            self.heard_from = self.start

    def note_style(self, t: float) -> None:
        """Its style (:attr:`style`) as decided at stream time ``t`` (s), if it changed."""
        if self.style != (self.styled[-1][1] if self.styled else ""):
            self.styled.append((float(t), self.style))

    def style_at(self, t: float) -> str:
        """The style decided by stream time ``t`` (s; ``""`` before the first decision), so
        that a frame shows what was known at its time, however the stream was cut."""
        out = ""
        for at, st in self.styled:
            if at > t:
                break
            out = st
        return out

    def forget_styles(self, t: float) -> None:
        """No frame to build reads a time before ``t``: keep the decision in force at ``t``
        and the later ones."""
        k = sum(at <= t for at, _ in self.styled)
        if k > 1:
            del self.styled[: k - 1]


class LevelGate(Stage):
    """Sections of music from the level of a mono stream.

    Parameters
    ----------
    sr : int
        Sample rate, Hz.
    silence_db : float
        Hops quieter than this RMS level (dB re full scale) are silence.
    gap_seconds : float
        Silence that long ends a section (>= 1 s).
    keep : int
        Sections kept (older ones are dropped).
    open_lag, close_lag : float
        How long the music gate takes to open after music starts and to close after it
        stops, s (the medians ``bench/music_gate.py`` measures: 2.5 and 1.6 s): a section the
        gate starts heard its music from ``open_lag`` before the gate opened; one it ends is
        quiet from ``close_lag`` before the gate closed.
    close_hold : float
        The gate must stay closed this long (s) before the section it closed ends (at the
        end of the hold, quiet from ``close_lag`` before the close): a cut between tracks, a
        break in the music, do not stop the dance.
    open_within : float
        A gate opening this soon after a section started (s; the gate's 90th-percentile
        opening time from silence, 4.6 s) means the music began with the section; a later one
        ends the section (speech, then music without a pause) and starts a new one.

    :meth:`process_online` takes a block of samples and returns the section events it
    brought (:class:`~livedance.frames.Event` ``"section"`` with ``data`` ``{"index": i,
    "state": "start" | "end"}``, at the section's start or end time); :attr:`sections` holds
    the sections, indexed from the stream's first (the last ``keep`` of them kept).
    """

    #: samples per hop (11.6 ms at 22.05 kHz): a section's first hop is known before any beat
    #: in it is reported (the tracker reports a beat >= 23 ms after it), so a beat's section
    #: never depends on how the stream was cut into blocks
    HOP = 256

    def __init__(self, sr: int, silence_db: float = -50.0, gap_seconds: float = 2.0,
                 keep: int = 64, open_lag: float = 2.5, close_lag: float = 1.5,
                 close_hold: float = 2.0, open_within: float = 5.0):
        if gap_seconds < 1.0:
            raise ValueError("gap_seconds must be >= 1 s")
        self.sr, self.silence_db, self.gap_seconds = int(sr), float(silence_db), float(gap_seconds)
        self.keep, self.open_lag, self.close_lag = int(keep), float(open_lag), float(close_lag)
        self.open_within, self.close_hold = float(open_within), float(close_hold)
        self.hold = False  # level changes wait for the music gate's decisions (the engine's)
        self.reset()

    def reset(self) -> None:
        self._rest = np.zeros(0, dtype=np.float32)  # samples of the unfinished hop
        self._hops = 0
        self._quiet = 0  # quiet hops in a row
        self._loud = False  # the level heard last is above silence
        self.music = False  # the level is above silence, as far as applied
        self.beat = False  # the music gate is open
        self._closed_at = math.inf  # when the gate closed in a danced section (held)
        self._held: list[tuple[float, str, float, float]] = []  # (time, kind, from, to)
        self.sections: Record = Record(self.keep)  # indexed from the stream's first
        self._starts = History(dtype=np.float64, keep=self.keep)

    def process_online(self, block: np.ndarray) -> list[Event]:
        """Feed a block of samples ``(n,)``; returns the sections started and ended in it.

        With :attr:`hold` set the level changes are held instead and nothing is returned:
        :meth:`apply_music` and :meth:`release` apply them in time order with the music
        gate's decisions, so the sections never depend on how far ahead of the gate the
        level was heard (the block size).
        """
        H, sr = self.HOP, self.sr
        x = np.concatenate([self._rest, block]) if len(self._rest) else block
        k = len(x) // H
        self._rest = x[k * H:].copy()
        if k == 0:
            return []
        ms = np.mean(np.square(x[: k * H].reshape(k, H), dtype=np.float64), axis=1)
        quiet = 10.0 * np.log10(ms + 1e-12) < self.silence_db
        need = int(math.ceil(self.gap_seconds * sr / H))
        n0 = self._hops
        self._hops += k
        if self._loud and not quiet.any():  # music goes on
            self._quiet = 0
            return []
        if not self._loud and quiet.all():  # silence goes on
            self._quiet += k
            return []
        for i, q in enumerate(quiet.tolist()):  # only where the level crosses
            if not q:
                self._quiet = 0
                if not self._loud:
                    self._loud = True
                    t = (n0 + i) * H / sr
                    self._held.append((t, "start", t, t))
                continue
            self._quiet += 1
            if self._loud and self._quiet == need:
                self._loud = False
                end = (n0 + i + 1) * H / sr
                self._held.append((end, "end", (n0 + i + 1 - need) * H / sr, end))
        return [] if self.hold else self.release(math.inf)

    @property
    def heard(self) -> int:
        """Stream samples whose level has been judged (whole hops; the rest waits for the
        next block)."""
        return self._hops * self.HOP

    @property
    def steady(self) -> bool:
        """The music gate is open in a section danced from its music, no close of it is being
        held, and no level change is held: what more audio can change is only that the gate
        closes (a section neither starts nor ends with it)."""
        if not self.beat or self._held or math.isfinite(self._closed_at) or \
                not len(self.sections):
            return False
        s = self.sections[-1]
        return math.isfinite(s.music_from) and not math.isfinite(s.end)

    def held_starts(self) -> list[int]:
        """Stream samples of the level starts held (not applied yet), in order."""
        return [int(round(t * self.sr)) for t, kind, _, _ in self._held if kind == "start"]

    def release(self, upto: float) -> list[Event]:
        """Apply the level changes held up to stream time ``upto`` (s); returns their events
        (``"section"`` ``{"index": i, "state": "start" | "end", "by": "level"}``; a start
        also carries its stream ``"sample"``)."""
        events = []
        while self._held and self._held[0][0] <= upto:
            t, kind, a, b = self._held.pop(0)
            if kind == "start":
                self.music = True
                events.append(self._open(Section(start=t, origin=t), "level"))
                events[-1].data["sample"] = int(round(t * self.sr))
                continue
            self.music = False
            s = self.sections[-1]
            if math.isfinite(s.end):
                continue  # the music gate has ended it already
            s.quiet_from, s.end = a, b
            events.append(Event("section", s.end, {"index": len(self.sections) - 1,
                                                   "state": "end", "by": "level"}))
        return events

    def _open(self, s: Section, by: str) -> Event:
        self.sections.append(s)
        self._starts.append(s.start)
        return Event("section", s.start, {"index": len(self.sections) - 1, "state": "start",
                                          "by": by})

    def apply_music(self, decisions) -> list[Event]:
        """Apply the music gate's decisions (:data:`livedance.audio.musicgate.DECISION` rows,
        in time order, stream times), each after the level changes held up to its time:
        sections danced from the gate's opening, ended when it closes, started anew when it
        opens again.  Returns the events (``"section"`` start and end, ``"by": "level"`` or
        ``"music"``; ``"gate"`` with ``{"music": bool, "bpm": float}``)."""
        events = []
        for row in decisions:
            t, beat = float(row["time"]), bool(row["music"])
            if self._held and self._held[0][0] <= t:
                events += self.release(t)
            s = self.sections[-1] if len(self.sections) else None
            live = s is not None and not math.isfinite(s.end)
            if not beat and t >= self._closed_at + self.close_hold - 1e-9:
                t0, self._closed_at = self._closed_at, math.inf
                if live:  # closed for the whole hold: the section ends
                    s.quiet_from, s.end = max(t0 - self.close_lag, s.music_from), t
                    events.append(Event("section", s.end, {
                        "index": len(self.sections) - 1, "state": "end", "by": "music"}))
                continue
            if beat == self.beat:
                continue
            self.beat = beat
            events.append(Event("gate", t, {"music": beat, "bpm": float(row["bpm"])}))
            if beat and math.isfinite(self._closed_at):
                self._closed_at = math.inf  # open again within the hold: the section goes on
                if live:
                    continue
            if beat:
                if live and not math.isfinite(s.music_from) and t <= s.start + self.open_within:
                    s.music_from = t  # the music began with the section
                elif self.music:  # music after speech or noise, without a pause
                    if live:  # a loud section without a beat so far (or with one that ended)
                        s.quiet_from = s.end = max(t, s.start)
                        events.append(Event("section", s.end, {
                            "index": len(self.sections) - 1, "state": "end", "by": "music"}))
                    origin = s.origin if s is not None else 0.0
                    # it starts at the opening: the beats before it were heard (and the dance
                    # clock read them) in the section before
                    start = max(t, s.end if s is not None else 0.0)
                    n = Section(start=start, music_from=t, origin=origin,
                                heard_from=max(t - self.open_lag,
                                               s.start if s is not None else 0.0, origin))
                    events.append(self._open(n, "music"))
            elif live and math.isfinite(s.music_from):  # the beat has gone: held, then ends
                self._closed_at = t
        return events

    def starts(self) -> tuple[np.ndarray, int]:
        """Start times (s) of the sections kept ``(m,)``, and the index of the first."""
        rows, first = self._starts.snapshot()
        return rows, first
