"""The beats the online tracker has reported, as the live engine keeps them.

Beats are indexed from the stream's start (beat 1234 is the 1235th beat heard) and never
revised; the last ``keep`` of them are kept (older ones are read by nothing).  Decisions taken
at stream time ``T`` use only the beats up to ``T - margin`` (:meth:`BeatLog.usable`): by then
every such beat has been reported, whatever the blocks.
"""

from __future__ import annotations

import numpy as np

from livedance.audio.beats import BeatEvent
from livedance.history import History

__all__ = ["BeatLog"]


class BeatLog:
    """Beat times, bar positions, tempi, meters and strengths of a stream.

    Parameters
    ----------
    keep : int
        Beats kept at least.

    Attributes
    ----------
    times : History of float
        Beat times, s.
    beat_in_bar, meters : History of int
        1-based position in the bar (1 = downbeat) and the meter the tracker gave each beat.
    bpm : History of float
        The tracker's tempo at each beat.
    strength : History of float
        How strongly each beat was heard (:attr:`~livedance.audio.beats.BeatEvent.strength`).
    heard : History of float
        The stream time (s) by which each beat was known to be one: its own time for a beat
        the tracker reported (it reports one within :attr:`DanceClock.BEAT_MARGIN
        <livedance.live.clock.DanceClock.BEAT_MARGIN>`), later for a beat filled in where
        the tracker missed one (:mod:`livedance.live.octave`).  Never decreasing.
    """

    def __init__(self, keep: int = 1024) -> None:
        self.times = History(dtype=np.float64, capacity=256, keep=keep)
        self.beat_in_bar = History(dtype=np.int64, capacity=256, keep=keep)
        self.bpm = History(dtype=np.float64, capacity=256, keep=keep)
        self.meters = History(dtype=np.int64, capacity=256, keep=keep)
        self.strength = History(dtype=np.float64, capacity=256, keep=keep)
        self.heard = History(dtype=np.float64, capacity=256, keep=keep)

    def clear(self) -> None:
        for h in (self.times, self.beat_in_bar, self.bpm, self.meters, self.strength,
                  self.heard):
            h.clear()

    def add(self, events: list[BeatEvent], heard: list[float] | None = None) -> None:
        """Record new beats (``heard``: when each was known, s; default its time)."""
        for i, ev in enumerate(events):
            self.heard.append(ev.time if heard is None else heard[i])
            self.times.append(ev.time)
            self.beat_in_bar.append(ev.beat_in_bar)
            self.bpm.append(ev.bpm)
            self.meters.append(ev.meter)
            self.strength.append(ev.strength)

    def __len__(self) -> int:
        """Beats reported since the stream's start."""
        rows, start = self.times.snapshot()
        return start + len(rows)

    @property
    def t(self) -> np.ndarray:
        """The beat times kept ``(n,)`` s (a view; the first is beat :attr:`first`)."""
        return self.times.view()

    @property
    def first(self) -> int:
        """Index of the first beat kept."""
        return self.times.start

    def upto(self, n: int) -> tuple[np.ndarray, int]:
        """The kept beat times before beat ``n`` (a view) and the index of the first."""
        rows, start = self.times.snapshot()
        return rows[: max(n - start, 0)], start

    def usable(self, t: float | None, margin: float) -> int:
        """Number of beats (from the stream's start) a decision at stream time ``t`` may use:
        those up to ``t - margin`` (all of them for ``t`` ``None``, the end of the stream)."""
        rows, start = self.times.snapshot()
        if t is None:
            return start + len(rows)
        return start + int(np.searchsorted(rows, t - margin, side="right"))
