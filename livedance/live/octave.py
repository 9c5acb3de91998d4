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

**A missed beat is filled in.**  The online tracker sometimes lets one beat pass unreported
(a quiet beat; 67 gaps of about two periods in the 29 corpus songs, 40 of them with an
annotated beat in the middle: ``bench/accents.py``).  The dance counts beats: without the
missing one its clock ran a beat ahead and held still for a beat when the next came, and
every later figure and bar line of the dance fell a beat off the music's bars.  So, every
tracked beat being danced (stride 1) and the last :data:`FILL_FIT` danced intervals steady (within
:attr:`DancedBeats.STEADY` of their median ``P``), when no tracked beat has come by
``FILL_LATE P`` after the beat expected at ``last + P`` (at most :data:`FILL_LATE_S`), that
beat is danced there, with the next place in the bar.  It is known only then
(:attr:`BeatLog.heard <livedance.live.beatlog.BeatLog.heard>`), so the clock and the
frames read it from then on, and the decisions (which read beats later still) always do:
the danced beats still do not depend on the blocks.  The period comes from tracked beats
alone (no filled one among the last ``FILL_FIT + 1``: a filled beat would make the intervals
it leaves look steady, and on a passage the tracker briefly doubled fills then went on at the
doubled tempo); a tracked beat less than :attr:`DancedBeats.OFF` ``P`` after a filled one is
the same beat heard late and is not danced again.
"""

from __future__ import annotations

import math

import numpy as np

from livedance.audio.beats import BeatEvent
from livedance.live.beatlog import BeatLog
from livedance.live.clock import DanceClock

__all__ = ["FILL_FIT", "FILL_LATE", "FILL_LATE_S", "MARGIN", "DancedBeats"]

#: a tracked beat is passed on once the analysis is this far past it (s): the dance clock's
#: own margin (the decisions read beats later still)
MARGIN = DanceClock.BEAT_MARGIN
#: danced intervals whose median is the period a missed beat is expected at
FILL_FIT = 4
#: a beat is missed when none has come this many periods after it was expected
FILL_LATE = 0.4
#: ... or this many seconds: a filled beat is known by ``FILL_LATE_S + MARGIN`` after its
#: time, within the decisions' margin (0.5 s: ``LiveEngine.DECIDE_MARGIN``)
FILL_LATE_S = 0.25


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
    filled : int
        Danced beats filled in where the tracker missed one.
    """

    #: a beat closer than this many danced periods to the last danced one is an off-beat
    OFF = 0.75
    #: tracked beats whose strengths choose the set danced
    WINDOW = 8
    #: the set danced changes when the other is heard this much more strongly
    SWITCH = 1.2
    #: danced intervals this close to their median (relative) are steady: a missed beat
    #: among them is filled in
    STEADY = 0.12

    def __init__(self, tracked: BeatLog, keep: int = 1024) -> None:
        self.tracked = tracked
        self.log = BeatLog(keep)
        self.reset()

    def reset(self) -> None:
        self.log.clear()
        self.stride = 1
        self.period = math.nan  # the danced period while halved, s
        self.halved = 0
        self.filled = 0
        self._next = 0  # the tracked beat to pass on next (index from the stream's start)
        self._last = -math.inf  # the time of the last beat danced (while halved), s
        self._fill = None  # the filled beat last danced: (time, danced period), or None
        self._filled_at = -(FILL_FIT + 2)  # the index of the last filled beat

    def pass_on(self, t: float | None) -> None:
        """Pass on the tracked beats up to stream time ``t - MARGIN`` (all for ``None``)."""
        tr = self.tracked
        times, start = tr.times.snapshot()
        self._next = max(self._next, start)  # (forgotten ones were passed on long ago)
        end = start + len(times) if t is None else \
            start + int(np.searchsorted(times, t - MARGIN, side="right"))
        limit = math.inf if t is None else t - MARGIN
        bib, bpm, meters = tr.beat_in_bar, tr.bpm, tr.meters
        out, heard = [], []
        for j in range(self._next, end):
            tj, b, m, r = float(times[j - start]), int(bib[j]), int(meters[j]), float(bpm[j])
            if self.stride == 1:
                self._filling(tj, out, heard)
                if self._fill is not None:
                    f, P = self._fill
                    self._fill = None
                    if tj - f < self.OFF * P:
                        continue  # the filled beat, heard late
                out.append(BeatEvent(tj, b, r, m, float(tr.strength[j])))
                heard.append(tj)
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
            heard.append(tj)
            self.halved += 1
        self._next = max(self._next, end)
        if self.stride == 1:  # at the end of the stream: as any time after it
            self._filling(limit, out, heard)
        self.log.add(out, heard)

    def _filling(self, until: float, out: list, heard: list) -> None:
        """Fill in the next beat if it is missed by stream time ``until`` (s): the next
        tracked beat is later than that, or not reported by then (see the module docstring).
        ``out`` and ``heard`` are the beats being passed on (appended to)."""
        times, start = self.log.times.snapshot()
        new = [e.time for e in out]
        n = len(times) + len(new)
        # the period comes from tracked beats alone (a fill would sustain itself), so never
        # two in a row either
        if n < FILL_FIT + 1 or start + n - self._filled_at <= FILL_FIT + 1:
            return
        last = np.concatenate([times[max(0, len(times) - FILL_FIT - 1):], new])[-FILL_FIT - 1:]
        d = np.diff(last)
        P = float(np.median(d))
        if not P > 0 or np.abs(d - P).max() > self.STEADY * P:
            return
        due = last[-1] + P
        late = due + min(FILL_LATE * P, FILL_LATE_S)
        if until < late:
            return
        k = start + len(times) - 1  # the last beat in the log
        prev = out[-1] if out else BeatEvent(float(times[-1]), int(self.log.beat_in_bar[k]),
                                             float(self.log.bpm[k]), int(self.log.meters[k]))
        m = max(int(prev.meter), 1)
        out.append(BeatEvent(float(due), int(prev.beat_in_bar) % m + 1, float(prev.bpm), m))
        heard.append(float(late))
        self._fill = (float(due), P)
        self._filled_at = start + n  # its index
        self.filled += 1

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
            self._fill = None
