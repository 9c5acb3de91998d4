"""The beats the dance follows: the tracker's, or every other one where the style is danced at
half the tracked tempo.

A beat tracker sometimes locks onto twice the music's tempo (a slow rumba at 65 BPM tracked at
130, every off-beat taken for a beat).  A rumba danced on those beats is danced twice too fast.
The style's tempo statistics say which octave it is danced in
(:meth:`~livedance.learn.style.StyleClassifier.octave`): when half the tracked tempo is the
more probable tempo of the style, the dance follows every other tracked beat — those the
tracker puts on the odd places of its bar (1 and 3: the strong beats; at double tempo its
"bar" is half the music's), never two tracked beats in a row.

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

import numpy as np

from livedance.audio.beats import BeatEvent
from livedance.live.beatlog import BeatLog

__all__ = ["MARGIN", "DancedBeats"]

#: a tracked beat is passed on once the analysis is this far past it (s); the dance clock and
#: the decisions read no beat sooner
MARGIN = 0.25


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
    halved : int
        Danced beats that came from a halved stretch (for status and tests).
    """

    def __init__(self, tracked: BeatLog, keep: int = 1024) -> None:
        self.tracked = tracked
        self.log = BeatLog(keep)
        self.reset()

    def reset(self) -> None:
        self.log.clear()
        self.stride = 1
        self.halved = 0
        self._next = 0  # the tracked beat to pass on next (index from the stream's start)
        self._last = -np.inf  # the time of the last beat danced (while halved), s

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
                out.append(BeatEvent(tj, b, r, m))
                continue
            # never two tracked beats in a row (by the tracker's tempo); in an even bar only
            # its strong places (a missed strong beat is a danced beat missed, not an off-beat
            # danced), in an odd one every other beat
            gap = (tj - self._last) * r / 60.0 if r > 0 else np.inf
            if gap < 1.5 or (m % 2 == 0 and b % 2 == 0):
                continue
            self._last = tj
            half = max(m // 2, 1)
            out.append(BeatEvent(tj, (b - 1) // 2 % half + 1, 0.5 * r, half))
            self.halved += 1
        self._next = end
        self.log.add(out)

    def set_stride(self, stride: int, t: float) -> None:
        """From stream time ``t`` on, dance every ``stride``-th tracked beat (1 or 2): the
        beats up to ``t - MARGIN`` are passed on as they were."""
        if stride not in (1, 2):
            raise ValueError("stride must be 1 or 2")
        self.pass_on(t)
        if stride != self.stride:
            self.stride = stride
            self._last = -np.inf  # the next strong beat is danced
