"""The level gate: the live stream cut into sections of music between silences.

The RMS level of every :attr:`LevelGate.HOP` samples decides: a section opens at the first hop
louder than ``silence_db`` and ends once the level has stayed below it for ``gap_seconds`` (a
pause, the next track of a set).  Hops are counted from the stream's start, so a section's
times never depend on how the stream was cut into blocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
    """

    start: float
    quiet_from: float = math.inf
    end: float = math.inf
    style: str = ""
    confidence: float = 0.0
    checks: int = 0
    votes: int = 0
    candidate: str = ""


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
                 keep: int = 64):
        if gap_seconds < 1.0:
            raise ValueError("gap_seconds must be >= 1 s")
        self.sr, self.silence_db, self.gap_seconds = int(sr), float(silence_db), float(gap_seconds)
        self.keep = int(keep)
        self.reset()

    def reset(self) -> None:
        self._rest = np.zeros(0, dtype=np.float32)  # samples of the unfinished hop
        self._hops = 0
        self._quiet = 0  # quiet hops in a row
        self.music = False
        self.sections: Record = Record(self.keep)  # indexed from the stream's first
        self._starts = History(dtype=np.float64, keep=self.keep)

    def process_online(self, block: np.ndarray) -> list[Event]:
        """Feed a block of samples ``(n,)``; returns the sections started and ended in it."""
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
        if self.music and not quiet.any():  # music goes on
            self._quiet = 0
            return []
        if not self.music and quiet.all():  # silence goes on
            self._quiet += k
            return []
        events = []
        for i, q in enumerate(quiet.tolist()):  # only where the level crosses
            if not q:
                self._quiet = 0
                if not self.music:
                    self.music = True
                    self.sections.append(Section(start=(n0 + i) * H / sr))
                    self._starts.append(self.sections[-1].start)
                    events.append(Event("section", self.sections[-1].start,
                                        {"index": len(self.sections) - 1, "state": "start"}))
                continue
            self._quiet += 1
            if self.music and self._quiet == need:
                self.music = False
                s = self.sections[-1]
                s.quiet_from, s.end = (n0 + i + 1 - need) * H / sr, (n0 + i + 1) * H / sr
                events.append(Event("section", s.end,
                                    {"index": len(self.sections) - 1, "state": "end"}))
        return events

    def starts(self) -> tuple[np.ndarray, int]:
        """Start times (s) of the sections kept ``(m,)``, and the index of the first."""
        rows, first = self._starts.snapshot()
        return rows, first
