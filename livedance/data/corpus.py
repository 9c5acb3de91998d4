"""Corpus data structures shared by every reader and every model.

A corpus is a set of :class:`Performance` (a piece of music with its beats and the expert's
figure sequence laid on them) and of :class:`FigureTake` (a motion-capture recording of one
figure as joint-angle frames).  Readers (ChoreoNet, manifest) build a :class:`Corpus`; the
learning code only sees these classes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Style codes and names of the ChoreoNet ballroom corpus.
STYLES = {"C": "cha-cha", "R": "rumba", "T": "tango", "W": "waltz"}

HOLD = "HOLD"


def label_key(label: str, style: str) -> str:
    """Model-internal figure name: :data:`HOLD` is shared by all styles, so it becomes
    ``"<style>-HOLD"`` (every other label already starts with its style)."""
    return f"{style}-{HOLD}" if label == HOLD else label


def display_label(key: str) -> str:
    """Inverse of :func:`label_key` (``"R-HOLD"`` → ``"HOLD"``)."""
    return HOLD if key.endswith(f"-{HOLD}") else key


@dataclass
class FigureSpan:
    """One figure of a choreography, counted in beats.

    ``label``: ``"<style>-<figure>"`` (e.g. ``"C-3"``) or :data:`HOLD`; ``take``: the recording
    used (``"C-3-2"``) or ``None``; ``start_beat``: index into the performance's beat array;
    ``n_beats``: length in beats.
    """

    label: str
    start_beat: int
    n_beats: int
    take: str | None = None

    @property
    def end_beat(self) -> int:
        return self.start_beat + self.n_beats

    @property
    def is_hold(self) -> bool:
        """True for :data:`HOLD` (stay still until the next figure)."""
        return self.label == HOLD

    @property
    def is_pose(self) -> bool:
        """True for a figure-0 start/end pose (``"<style>-0"``)."""
        return self.label.endswith("-0") and self.label != HOLD


@dataclass
class Performance:
    """A danced piece: music, beats and the figure sequence on them.

    ``beats``: beat times ``(n_beats,)`` in s; ``beat_in_bar``: ``(n_beats,)`` int, 1 = downbeat;
    ``figures``: in time order, contiguous (each starts where the previous ends);
    ``fit``: how well the reader could lay the figures on the beats (reader-specific keys).
    """

    id: str
    style: str
    audio: Path | None
    beats: np.ndarray
    beat_in_bar: np.ndarray
    figures: list[FigureSpan]
    meter: int = 4
    fit: dict = field(default_factory=dict)

    def figure_times(self, i: int) -> tuple[float, float]:
        """Start and end time (s) of figure ``i``; the end of the last beat is extrapolated."""
        f = self.figures[i]
        return beat_time(self.beats, f.start_beat), beat_time(self.beats, f.end_beat)


def beat_time(beats: np.ndarray, index: float) -> float:
    """Time (s) of a (fractional) beat index; extrapolated with the edge beat period."""
    n = len(beats)
    if n == 0:
        raise ValueError("no beats")
    if n == 1:
        return float(beats[0])
    if index <= 0:
        return float(beats[0] + index * (beats[1] - beats[0]))
    if index >= n - 1:
        return float(beats[-1] + (index - (n - 1)) * (beats[-1] - beats[-2]))
    i = int(np.floor(index))
    return float(beats[i] + (index - i) * (beats[i + 1] - beats[i]))


@dataclass
class FigureTake:
    """A recording of one figure.

    ``angles``: ``(n_frames, n_dof)`` joint-angle frames in the canonical skeleton's channel
    order (root translation in m, then rotations in rad); ``fps``: frame rate (Hz);
    ``n_beats``: beats the figure lasts; ``source``/``frames``: capture file and frame range
    (start inclusive, end exclusive); ``subject``: key of the performer's skeleton in
    :attr:`Corpus.subjects` (bone lengths of that capture); ``fk_rms``: forward-kinematics error
    of the solved angles against the marker joint centres over the take (m), when known.
    """

    label: str
    take: str
    angles: np.ndarray
    fps: float
    n_beats: int
    source: Path | None = None
    frames: tuple[int, int] | None = None
    subject: str | None = None
    fk_rms: float | None = None

    @property
    def duration(self) -> float:
        """Length in seconds."""
        return len(self.angles) / float(self.fps)


@dataclass
class Corpus:
    """Performances plus figure takes (label → takes); ``skeleton`` is the canonical one
    (a :class:`livedance.motion.skeleton.Skeleton`), ``subjects`` the per-capture skeletons,
    ``notes`` what the reader skipped or repaired."""

    performances: list[Performance]
    takes: dict[str, list[FigureTake]]
    skeleton: object | None = None
    root: Path | None = None
    subjects: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def all_takes(self) -> list[FigureTake]:
        return [t for label in sorted(self.takes) for t in self.takes[label]]

    def find_take(self, name: str) -> FigureTake:
        """A take by take name (``"C-3-2"``) or the first take of a label (``"C-3"``)."""
        for t in self.all_takes():
            if t.take == name:
                return t
        if self.takes.get(name):
            return self.takes[name][0]
        raise KeyError(name)

    def styles(self) -> list[str]:
        return sorted({p.style for p in self.performances})

    def labels(self) -> list[str]:
        return sorted({f.label for p in self.performances for f in p.figures})
