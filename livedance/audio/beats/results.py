"""What the beat trackers give: a beat found online, the online tracker's view after a block,
and a whole signal's beats."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["BeatEvent", "BeatReport", "BeatResult"]


@dataclass
class BeatEvent:
    """A beat found online.

    Attributes
    ----------
    time : float
        Stream time of the beat (s).
    beat_in_bar : int
        Position in the bar (1 = downbeat).
    bpm : float
        Tempo of the most probable state when the beat was found (BPM).
    meter : int
        Beats per bar of the most probable (meter, beat in bar).
    strength : float
        The strongest beat activation ``P(beat) + P(downbeat)`` since the previous beat (its
        peak's first frames excepted): how strongly this beat was heard (``nan`` with the
        hand-made cues).  The activation is computed in float32 batches, so it may differ in
        the ninth digit with the block size; it is not part of a beat's equality (the beats
        themselves are identical for any blocks: ``tests/test_beats.py``).
    """

    time: float
    beat_in_bar: int
    bpm: float
    meter: int
    strength: float = field(default=float("nan"), compare=False)


@dataclass
class BeatReport:
    """The online tracker's view after a block.

    Attributes
    ----------
    time : float
        Stream time (s) up to which audio has been analysed.
    beats : ndarray, shape (n,), s
        All beats so far.
    beat_in_bar : ndarray, shape (n,), int
        Their positions in the bar (1 = downbeat).
    next_beat, next_downbeat : float
        Predicted times (s, ``nan`` before lock).
    bpm : float
        Tempo (BPM).
    position : float
        Current position in the bar in beats (0 ≤ position < meter, 0 = on the downbeat).
    meter : int
    confidence : float
        In [0, 1].
    active : bool
        Music is playing.
    """

    time: float = 0.0
    beats: np.ndarray = field(default_factory=lambda: np.zeros(0))
    beat_in_bar: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    next_beat: float = float("nan")
    next_downbeat: float = float("nan")
    bpm: float = float("nan")
    position: float = float("nan")
    meter: int = 4
    confidence: float = 0.0
    active: bool = False


@dataclass
class BeatResult:
    """Whole-signal tracking.

    Attributes
    ----------
    beats : ndarray, shape (n,), s
    beat_in_bar : ndarray, shape (n,), int
        1 = downbeat.
    bpm : ndarray, shape (n,)
        Per-beat tempo (BPM) from the interval to the next beat (the last repeats the one
        before; ``nan`` with fewer than two beats).
    meter : int
        Most frequent meter.
    onset : ndarray, shape (n_frames, 3)
        Onset cues at ``fps``.
    fps : float
        Frame rate of ``onset`` (frames/s).
    """

    beats: np.ndarray
    beat_in_bar: np.ndarray
    bpm: np.ndarray
    meter: int
    onset: np.ndarray
    fps: float

    @classmethod
    def from_beats(cls, beats: np.ndarray, bib: np.ndarray, onset: np.ndarray,
                   fps: float) -> BeatResult:
        """The result of beats ``(n,)`` s and their positions ``bib`` ``(n,)``: per-beat tempo
        from the beat intervals, meter the most common bar length between consecutive
        downbeats (4 without beats)."""
        if len(beats) >= 2:
            ibi = np.diff(beats)
            bpm = 60.0 / np.append(ibi, ibi[-1])
        else:
            bpm = np.full(len(beats), np.nan)
        if len(bib):
            # meter: the most common bar length between consecutive downbeats
            down = np.nonzero(bib == 1)[0]
            lens = np.diff(down)
            meter = int(np.bincount(lens).argmax()) if len(lens) else int(bib.max())
        else:
            meter = 4
        return cls(np.asarray(beats, float), np.asarray(bib, int), bpm, meter, onset, fps)

    @property
    def downbeats(self) -> np.ndarray:
        """Times (s) of the beats with ``beat_in_bar == 1``, shape (n_bars,)."""
        return self.beats[self.beat_in_bar == 1]

    @property
    def tempo(self) -> float:
        """Median tempo in BPM (``nan`` without beats)."""
        if len(self.beats) < 2:
            return float("nan")
        return float(60.0 / np.median(np.diff(self.beats)))
