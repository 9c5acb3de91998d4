"""The beats the dance follows: the tracker's, or every other one where the style is danced at
half the tracked tempo.

A beat tracker sometimes locks onto twice the music's tempo (a slow rumba at 65 BPM tracked at
130, every off-beat taken for a beat), for a whole piece or for a passage.  A rumba danced on
those beats is danced twice too fast.  The style's tempo statistics say which octave it is
danced in (:meth:`~livedance.learn.style.StyleClassifier.octave`): when half the tracked tempo
is the more probable tempo of the style, the dance follows every other tracked beat, at the
danced period ``P`` (twice the tracked one when it was decided):

* a tracked beat less than ``0.75 P`` after the last danced one is an off-beat, skipped;
* while the tracker runs at double tempo (the beat before was such an off-beat), and where a
  beat falls off the danced grid (half a period off: the tracker missed one), the danced
  beats are those of the two alternating sets that is heard the more strongly: a beat whose
  set (the tracked beats of the last 8 an even number of half periods before it) is weaker by
  a fifth than the other set is skipped, and the other set followed from the next beat on
  (the beat
  activation at a real beat is ~1.6 times that at the off-beat on the corpus' rumba tracked
  at double tempo; the tracker's own bar places got the set right on that song but wrong on a
  passage of another);
* once the tracker is back at the danced tempo every beat is more than ``0.75 P`` after the
  last, and each is danced (until the next review sets the stride back to 1).

:class:`DancedBeats` passes the tracker's beats on in stream-time order, each once the
analysis has passed it by :data:`MARGIN` (when every consumer of the dance may read it:
:attr:`~livedance.live.clock.DanceClock.BEAT_MARGIN`).  A change of octave decided at stream
time ``t`` therefore applies to the beats after ``t - MARGIN``: no beat the dance could have
read is taken back, so the danced beats do not depend on how the stream was cut into blocks.
Doubling (a tango tracked at half its tempo) would need beats between the tracked ones,
predicted before the next one is heard; it is not done: such a dance stays on the tracked
beats.
"""

from __future__ import annotations

import math

import numpy as np

from livedance.audio.beats import BeatEvent
from livedance.live.beatlog import BeatLog
from livedance.live.clock import DanceClock

__all__ = ["MARGIN", "DancedBeats"]

#: a tracked beat is passed on once the analysis is this far past it (s): the dance clock's
#: own margin (the decisions read beats later still)
MARGIN = DanceClock.BEAT_MARGIN


class DancedBeats:
    """The danced beats of a stream, from its tracked ones (see the module docstring).

    Parameters
    ----------
    tracked : BeatLog
        The tracker's beats (read).
    keep : int
        Danced beats kept at least.

    Attributes
    ----------
    log : BeatLog
        The danced beats: times (s), places in the bar, tempi (BPM) and meters.  At half
        tempo a beat's tempo is half the tracker's, and its bar is the tracker's bar of four
        (two) halved: 2 (1) danced beats.
    stride : int
        1: every tracked beat is danced; 2: every other one.
    period : float
        The danced period while halved (twice the tracked one when it was decided), s.
    halved : int
        Danced beats that came from a halved stretch (for status and tests).
    """

    #: a beat closer than this many danced periods to the last danced one is an off-beat
    OFF = 0.75
    #: tracked beats whose strengths choose the set danced
    WINDOW = 8
    #: the set danced changes when the other is heard this much more strongly
    SWITCH = 1.2

    def __init__(self, tracked: BeatLog, keep: int = 1024) -> None:
        self.tracked = tracked
        self.log = BeatLog(keep)
        self.reset()

    def reset(self) -> None:
        self.log.clear()
        self.stride = 1
        self.period = math.nan  # the danced period while halved, s
        self.halved = 0
        self._next = 0  # the tracked beat to pass on next (index from the stream's start)
        self._last = -math.inf  # the time of the last beat danced (while halved), s

    def pass_on(self, t: float | None) -> None:
        """Pass on the tracked beats up to stream time ``t - MARGIN`` (all for ``None``)."""
        tr = self.tracked
        times, start = tr.times.snapshot()
        self._next = max(self._next, start)  # (forgotten ones were passed on long ago)
        end = start + len(times) if t is None else \
            start + int(np.searchsorted(times, t - MARGIN, side="right"))
        if end <= self._next:
            return
        bib, bpm, meters = tr.beat_in_bar, tr.bpm, tr.meters
        out = []
        for j in range(self._next, end):
            tj, b, m, r = float(times[j - start]), int(bib[j]), int(meters[j]), float(bpm[j])
            if self.stride == 1:
                out.append(BeatEvent(tj, b, r, m, float(tr.strength[j])))
                continue
            P = self.period
            gap = (tj - self._last) / P
            if gap < self.OFF:
                continue  # an off-beat
            # while the tracker runs at double tempo (the beat before was an off-beat), or
            # off the danced grid (a beat was missed), the stronger set is danced
            doubled = j > start and (tj - float(times[j - 1 - start])) / P < self.OFF
            off_grid = math.isfinite(gap) and 0.25 < gap % 1.0 < 0.75
            if (doubled or off_grid) and self._weaker(j, start):
                self._last = tj - 0.5 * P  # the other set, from the next beat on
                continue
            self._last = tj
            half = max(m // 2, 1)
            out.append(BeatEvent(tj, (b - 1) // 2 % half + 1, 0.5 * r, half,
                                 float(tr.strength[j])))
            self.halved += 1
        self._next = end
        self.log.add(out)

    def _weaker(self, j: int, start: int) -> bool:
        """Whether beat ``j``'s set — the tracked beats of the last :attr:`WINDOW` an even
        number of half danced periods before it — is heard more weakly, by :attr:`SWITCH`,
        than the other set (those an odd number before it)."""
        lo = max(start, j - self.WINDOW + 1)
        times = self.tracked.times.view()[lo - start: j + 1 - start]
        s = self.tracked.strength.view()[lo - start: j + 1 - start]
        odd = np.rint((times[-1] - times) / (0.5 * self.period)).astype(np.int64) % 2 == 1
        own, other = s[~odd], s[odd]
        if len(own) < 2 or len(other) < 2 or \
                not (np.isfinite(own).all() and np.isfinite(other).all()):
            return False
        return float(np.mean(other)) > self.SWITCH * float(np.mean(own))

    def set_stride(self, stride: int, t: float, bpm: float = math.nan) -> None:
        """From stream time ``t`` on, dance every ``stride``-th tracked beat (1, or 2 at the
        tracked tempo ``bpm``): the beats up to ``t - MARGIN`` are passed on as they were."""
        if stride not in (1, 2):
            raise ValueError("stride must be 1 or 2")
        if stride == 2 and not bpm > 0:
            raise ValueError("halving needs the tracked tempo")
        self.pass_on(t)
        if stride == 2:
            self.period = 120.0 / bpm
        if stride != self.stride:
            self.stride = stride
            self._last = -math.inf  # the next beat of the stronger set is danced
