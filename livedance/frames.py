"""The hand-off from the dance to the sinks: one :class:`Frame` per output frame, events included.

Whoever makes the dance — the live engine (:mod:`livedance.live`) or an offline motion
(:class:`MotionSource`) — builds :class:`Frame` s here, once, and every sink (OSC, VMC, BVH,
the window, …) only packs what it needs of them.  What a frame carries is computed where the
dance is known and nowhere else:

* the pose: angles, and the joint world positions and world/local rotations from one forward
  kinematics call per block of frames (:class:`Kinematics`, :func:`fast_fk`), made when a
  sink first asks for them (a run without a sink that needs them never pays for them);
* the beat: fractional beat index, beat in bar, meter, tempo, bar phase and the current beat's
  time (:func:`beat_fields`, the one derivation of bar phase and beat time);
* the events: ``beat_start`` — the beat that falls on this frame: beat ``k >= 0`` is given to
  the frame *nearest* its predicted time (the first frame whose beat index plus half a frame's
  worth of beats reaches ``k``), so a receiver that acts on arrival hits the beat within half a
  frame, early or late; with it ``beat_start_time`` (the beat's predicted time) and
  ``beat_start_bib`` (its place in the bar) — and ``figure_start`` —
  the figure changed at this frame (the first frame too) (:func:`beat_starts`,
  :func:`figure_starts`); and ``events``, what the engine decided since the previous frame
  (:class:`Event`: a style, a section, …).

A :class:`FrameSource` gives the frame of any output index; the player
(:class:`livedance.sinks.player.Player`) asks it for the frame due on its clock.  When the
player must skip frames it carries their events onto the next frame it sends, so no sink
misses a beat (:meth:`Frame.carrying`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from livedance.motion.skeleton import Skeleton

__all__ = ["Event", "Frame", "FrameBuilder", "FrameSource", "Kinematics", "MotionSource",
           "StopPlayback",
           "beat_fields", "beat_starts", "fast_fk", "figure_starts", "half_frame"]


class StopPlayback(Exception):  # noqa: N818 - a signal, not an error
    """Playback should end: raised by a source whose stream has ended, or by a sink's
    ``send`` (the user closed the window)."""


@dataclass(frozen=True)
class Event:
    """Something the engine decided or noticed: ``kind`` (``"style"``, ``"section"``, …),
    ``t`` the stream time (s) it refers to, and its ``data``."""

    kind: str
    t: float
    data: dict


class Kinematics:
    """The forward kinematics of a block of poses, computed once, when first asked for.

    Parameters
    ----------
    skeleton : Skeleton or None
    angles : ndarray, shape (n, n_dof)
        The block's poses.
    fk : tuple of ndarray, optional
        Kinematics already known: positions ``(n, J, 3)`` m, world and local rotations
        ``(n, J, 3, 3)`` (:meth:`given`).

    The frames of one block share it (:attr:`Frame.kinematics`, :attr:`Frame.row`); the first
    sink that reads a frame's :attr:`~Frame.positions`, :attr:`~Frame.rotations` or
    :attr:`~Frame.local` pays for the whole block (:func:`fast_fk`, one vectorised call), the
    others read it.  Two threads asking at once may both compute it; they get equal arrays.
    """

    __slots__ = ("skeleton", "angles", "_fk")

    def __init__(self, skeleton: Skeleton | None, angles: np.ndarray, fk: tuple | None = None):
        self.skeleton, self.angles, self._fk = skeleton, angles, fk

    @classmethod
    def given(cls, positions: np.ndarray, rotations: np.ndarray,
              local: np.ndarray) -> Kinematics:
        """One frame's kinematics as known: positions ``(J, 3)``, world and local rotations
        ``(J, 3, 3)`` (a frame made by hand, e.g. in a test or a bench)."""
        return cls(None, np.zeros((1, 0)),
                   (np.asarray(positions)[None], np.asarray(rotations)[None],
                    np.asarray(local)[None]))

    def get(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions ``(n, J, 3)`` m, world rotations and local rotations ``(n, J, 3, 3)``."""
        fk = self._fk
        if fk is None:
            fk = self._fk = fast_fk(self.skeleton, self.angles)
        return fk

    @property
    def computed(self) -> bool:
        """Whether the kinematics have been made (or were given)."""
        return self._fk is not None


@dataclass
class Frame:
    """One output frame of the dance.

    Attributes
    ----------
    index : int
        Output frame number (``time_s = t0 + index / fps`` of its source).
    time_s : float
        Song (stream) time, s.
    angles : ndarray, shape (n_dof,)
        The pose: root translation (m), then Euler angles (rad), in the
        :class:`~livedance.motion.skeleton.Skeleton` channel layout.
    kinematics : Kinematics
        The forward kinematics of the frame's block (made when first read).
    row : int
        This frame's row in ``kinematics``.
    label : str
        The figure (model key, e.g. ``"C-3"``; ``""`` while standing).
    beat : float
        Fractional beat index from the song's first beat (negative before it, ``-1`` while
        no beat is followed).
    beat_in_bar : int
        1-based position of the current beat in its bar (1 = downbeat).
    bar_phase : float
        Position in the bar, in [0, 1).
    meter : int
        Beats per bar.
    bpm : float
        Tempo of the current beat interval (0 while no beat is followed).
    beat_time : float
        Song time (s) of the current beat.
    style : str
        Style code (``"C"``, ``"R"``, ``"T"``…; ``""`` until known).
    fps : float
        The output frame rate.
    beat_start : int or None
        The beat whose predicted time is nearest this frame (it may lie up to half a frame
        ahead), else ``None``.
    beat_start_time : float
        That beat's predicted song time, s (``nan`` without one).
    beat_start_bib : int
        Its place in its bar (1 = downbeat; 0 without one).
    figure_start : bool
        The figure changed at this frame (the first frame of a stream too).
    events : tuple of Event
        What the engine decided since the previous frame (and, from the player, a
        ``"dropped_frames"`` event when frames were skipped before this one).
    wall_time : float
        When the frame's song time is heard (``time.time()`` s), set by the player as it
        sends the frame (``nan`` before): a sink that schedules ahead maps any song time
        ``t`` to ``wall_time + (t - time_s)``.  For a played song, when it reaches the
        speaker; for a live input, when its sound reached the converter (the input's ADC
        time), less ``--latency-offset``.
    lag : float
        Seconds from ``wall_time`` to when the player sent the frame: under a frame when the
        frames are sent as they are heard (a song read ahead), the input path and the
        analysis for a live input (its frames can only follow what was heard; its beats are
        predicted onto ``wall_time``'s timeline, :class:`~livedance.sinks.osc.OscSink`).
    """

    index: int
    time_s: float
    angles: np.ndarray
    kinematics: Kinematics
    row: int
    label: str
    beat: float
    beat_in_bar: int
    bar_phase: float
    meter: int
    bpm: float
    beat_time: float
    style: str
    fps: float = 60.0
    beat_start: int | None = None
    figure_start: bool = False
    events: tuple = ()
    wall_time: float = float("nan")
    beat_start_time: float = float("nan")
    beat_start_bib: int = 0
    lag: float = 0.0

    @property
    def positions(self) -> np.ndarray:
        """Joint world positions ``(J, 3)`` (m; Y up, facing +Z, left = +X)."""
        return self.kinematics.get()[0][self.row]

    @property
    def rotations(self) -> np.ndarray:
        """Joint world rotations ``(J, 3, 3)``."""
        return self.kinematics.get()[1][self.row]

    @property
    def local(self) -> np.ndarray:
        """Parent-relative rotations ``(J, 3, 3)`` (identity for end sites)."""
        return self.kinematics.get()[2][self.row]

    @property
    def has_beat(self) -> bool:
        """A beat is being followed (music is playing)."""
        return bool(self.beat >= 0 and self.bpm > 0)

    def carrying(self, skipped: list[Frame]) -> Frame:
        """This frame with the events of ``skipped`` frames (dropped before it) added: the
        newest of their beats if this frame has none, a figure start if one did, and their
        engine events first."""
        if not skipped:
            return self
        kw = {}
        last = next((f for f in reversed(skipped) if f.beat_start is not None), None)
        if self.beat_start is None and last is not None:
            kw = {"beat_start": last.beat_start, "beat_start_time": last.beat_start_time,
                  "beat_start_bib": last.beat_start_bib}
        fig = self.figure_start or any(f.figure_start for f in skipped)
        events = tuple(e for f in skipped for e in f.events) + self.events
        return replace(self, figure_start=fig, events=events, **kw)


class FrameSource(Protocol):
    """Frames at ``fps`` from song time ``t0``: ``frame(i)`` is the frame at
    ``t0 + i / fps``; ``n_frames`` is ``None`` for an endless (live) source, which raises
    :class:`StopPlayback` from ``frame`` once its stream has ended."""

    fps: float
    t0: float
    n_frames: int | None
    skeleton: Skeleton

    def frame(self, i: int) -> Frame: ...


def fast_fk(sk: Skeleton, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What every sink needs of a pose, for a block of frames at once.

    Parameters
    ----------
    sk : Skeleton
    angles : ndarray, shape (n, n_dof) or (n_dof,)

    Returns
    -------
    positions : ndarray, shape (n, J, 3)
        Joint world positions (m).
    world : ndarray, shape (n, J, 3, 3)
        World rotations.
    local : ndarray, shape (n, J, 3, 3)
        Parent-relative rotations.

    From :meth:`~livedance.motion.skeleton.Skeleton.split` and
    :meth:`~livedance.motion.skeleton.Skeleton.fk_matrices` (numpy Euler rotations grouped by
    order, the tree walked one depth level at a time): a fraction of a millisecond per frame
    (``bench/sinks.py``).
    """
    a = np.atleast_2d(np.asarray(angles, dtype=float))
    root, local = sk.split(a)
    pos, world = sk.fk_matrices(root, local, return_rotations=True)
    return pos, world, local


def beat_fields(time_s: np.ndarray, beat: np.ndarray, beat_in_bar: np.ndarray,
                meter: np.ndarray, bpm: np.ndarray, beat_time: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Bar phase and the current beat's time of frames, the one place they are derived.

    Parameters
    ----------
    time_s, beat, bpm : ndarray, shape (n,)
        Frame times (s), fractional beat indices, tempi (BPM; 0 = none).
    beat_in_bar, meter : ndarray of int, shape (n,)
        The current beat's 1-based position in its bar, beats per bar.
    beat_time : ndarray, shape (n,), optional
        The current beat's time when it is known (an offline song's beats); otherwise it is
        the time the beat began at ``bpm`` (``time_s - frac · 60 / bpm``).

    Returns
    -------
    bar_phase : ndarray, shape (n,)
        ``((beat_in_bar - 1) + frac) / meter`` with ``frac`` the beat's fraction in [0, 1].
    beat_time : ndarray, shape (n,)
    """
    beat = np.asarray(beat, dtype=float)
    k = np.floor(beat + 1e-6)
    with np.errstate(invalid="ignore"):
        frac = np.where(np.isfinite(beat), np.minimum(np.maximum(beat - k, 0.0), 1.0), 0.0)
    if beat_time is None:
        bpm = np.asarray(bpm, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            beat_time = np.where(bpm > 0, time_s - frac * 60.0 / bpm, time_s)
    phase = ((np.maximum(np.asarray(beat_in_bar), 1) - 1) + frac) / np.asarray(meter)
    return phase, np.asarray(beat_time, dtype=float)


def half_frame(bpm: np.ndarray, fps: float) -> np.ndarray:
    """Half a frame period in beats at tempo ``bpm (n,)`` (0 where there is no tempo)."""
    bpm = np.asarray(bpm, dtype=float)
    return np.where(bpm > 0, bpm / 60.0 / (2.0 * fps), 0.0)


def beat_starts(beat: np.ndarray, half: np.ndarray, prev: int | None = None) -> np.ndarray:
    """The beat nearest each frame of a run of consecutive frames, or ``-1``.

    Parameters
    ----------
    beat : ndarray, shape (n,)
        The frames' fractional beat index.
    half : ndarray, shape (n,)
        Half a frame period in beats at each frame (:func:`half_frame`).
    prev : int or None
        ``floor(beat + half)`` of the frame before the first (``None``: the first frame of a
        stream, which takes a beat only if it lies within its own half frame either side).

    Returns
    -------
    ndarray of int, shape (n,)
        Beat ``k`` goes to the first frame where ``beat + half`` reaches ``k`` — the frame
        whose period, centred on it, holds the beat's time (or the first after it, if the
        clock stepped over it).
    """
    b = np.asarray(beat, dtype=float) + np.asarray(half, dtype=float)
    k = np.floor(b + 1e-6).astype(np.int64)
    before = np.empty_like(k)
    before[1:] = k[:-1]
    fire = k >= 0
    if len(k):
        if prev is None:
            fire[0] &= b[0] - k[0] < 2.0 * float(half[0]) + 1e-6
            before[0] = k[0]
        else:
            before[0] = prev
        fire[1:] &= k[1:] != before[1:]
        if prev is not None:
            fire[0] &= k[0] != prev
    return np.where(fire, k, -1)


def figure_starts(labels: np.ndarray, prev: str | None = None) -> np.ndarray:
    """Whether the figure changes at each frame of a run (the first frame of a stream, with
    ``prev`` ``None``, always starts one).  ``labels (n,)`` str → bool ``(n,)``."""
    lab = np.asarray(labels, dtype=object)
    out = np.ones(len(lab), dtype=bool)
    if len(lab) > 1:
        out[1:] = lab[1:] != lab[:-1]
    if len(lab) and prev is not None:
        out[0] = lab[0] != prev
    return out


class FrameBuilder:
    """:class:`Frame` s of a stream built block by block as the poses are made (a live source).

    Parameters
    ----------
    skeleton : Skeleton
    fps : float
        The output rate.
    meter : int
        Beats per bar when a row gives none.

    :meth:`build` makes the frames of the next rows (one FK call for the block) and keeps
    what the events of the next block depend on (the last beat index and figure), so frames
    built in any blocks equal frames built at once; :meth:`reset` starts a new stream.
    """

    def __init__(self, skeleton: Skeleton, fps: float = 60.0, meter: int = 4):
        self.skeleton, self.fps, self.meter = skeleton, float(fps), int(meter)
        self.reset()

    def reset(self) -> None:
        self.next_index = 0
        self._beat: int | None = None
        self._label: str | None = None

    def build(self, time_s, angles, labels, beat, beat_in_bar, bpm, style, meter=None,
              beat_time=None, events=None) -> list[Frame]:
        """Frames ``next_index, next_index + 1, …`` of the rows.

        Parameters
        ----------
        time_s : ndarray, shape (n,)
            Times, s.
        angles : ndarray, shape (n, n_dof)
            Poses.
        labels, style : sequence of str, length n
            Figure and style of each frame.
        beat, bpm : ndarray, shape (n,)
            Fractional beat index and tempo.
        beat_in_bar, meter : ndarray of int, shape (n,)
            (``meter`` default: the builder's.)
        beat_time : ndarray, shape (n,), optional
            The current beat's time when known (see :func:`beat_fields`).
        events : list of tuple of Event, optional
            Each frame's engine events.
        """
        n = len(time_s)
        if n == 0:
            return []
        A = np.asarray(angles, dtype=float)
        kin = Kinematics(self.skeleton, A)
        t = np.asarray(time_s, dtype=float)
        b = np.asarray(beat, dtype=float)
        bib = np.asarray(beat_in_bar, dtype=np.int64)
        mt = np.full(n, self.meter) if meter is None else \
            np.where(np.asarray(meter) > 0, np.asarray(meter), self.meter)
        bpm = np.asarray(bpm, dtype=float)
        phase, bt = beat_fields(t, b, bib, mt, bpm, beat_time)
        half = half_frame(bpm, self.fps)
        starts = beat_starts(b, half, self._beat)
        on = starts >= 0
        if on.any():
            # the beat given to a frame may be the next one: its time and place in the bar
            ahead = np.where(on, starts - np.floor(b + 1e-6), 0.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                st_time = np.where(on, bt + ahead * 60.0 / bpm, np.nan)
            st_bib = np.where(on, (np.maximum(bib, 1) - 1 + ahead.astype(np.int64)) % mt + 1,
                              0).tolist()
        else:  # most frames start no beat
            st_time, st_bib = np.full(n, np.nan), [0] * n
        figs = figure_starts(labels, self._label).tolist()
        self._beat = int(np.floor(b[-1] + half[-1] + 1e-6))
        self._label = str(labels[-1])
        i0 = self.next_index
        self.next_index += n
        ev = events if events is not None else [()] * n
        # one conversion per field (Python scalars, the same values as item by item)
        tl, bl, bibl, phl, mtl, bpml, btl = (x.tolist() for x in (
            t, b, bib, phase, mt.astype(np.int64, copy=False), bpm, bt))
        stl, sttl = starts.tolist(), st_time.tolist()
        return [Frame(i0 + i, tl[i], A[i], kin, i, str(labels[i]), bl[i], bibl[i], phl[i],
                      mtl[i], bpml[i], btl[i], str(style[i]), self.fps,
                      stl[i] if stl[i] >= 0 else None, figs[i], tuple(ev[i]),
                      beat_start_time=sttl[i], beat_start_bib=st_bib[i])
                for i in range(n)]


class MotionSource:
    """The frames of an offline :class:`~livedance.motion.synthesize.Motion`, by index.

    Parameters
    ----------
    motion : Motion
    skeleton : Skeleton
    beats : ndarray, shape (n,)
        The song's beat times, s.
    beat_in_bar : ndarray of int, shape (n,)
        Their bar positions (1 = downbeat).
    style : str
    meter : int, optional
        Beats per bar (default the largest ``beat_in_bar``).
    block : int
        Frames per forward-kinematics block (one block kept).

    Beat positions, bar phase, tempo and beat times before the first or after the last beat
    are extrapolated with the first/last beat period; the events are those of the frames fed
    one after the other (:func:`beat_starts`, :func:`figure_starts`).
    """

    def __init__(self, motion, skeleton: Skeleton, beats: np.ndarray, beat_in_bar: np.ndarray,
                 style: str = "", meter: int | None = None, block: int = 64):
        self.motion, self.skeleton = motion, skeleton
        self.fps, self.t0 = float(motion.fps), float(motion.t0)
        self.angles = np.asarray(motion.angles, dtype=float)
        self.n_frames: int | None = len(self.angles)
        if self.angles.ndim != 2 or self.angles.shape[1] != skeleton.n_dof:
            raise ValueError(f"motion frames must be (T, {skeleton.n_dof})")
        self.style, self.block = str(style), int(block)
        beats = np.asarray(beats, dtype=float)
        bib = np.asarray(beat_in_bar, dtype=int)
        if len(beats) < 2 or len(bib) != len(beats):
            raise ValueError("need at least two beats and one beat_in_bar per beat")
        self.meter = int(meter or bib.max())
        b = np.asarray(motion.beat, dtype=float)
        k = np.floor(b + 1e-6).astype(int)
        n = len(beats)
        ref = np.clip(k, 0, n - 1)
        self.beat_in_bar = (bib[ref] - 1 + (k - ref)) % self.meter + 1
        kk = np.clip(k, 0, n - 2)
        ibi = beats[kk + 1] - beats[kk]
        self.bpm = 60.0 / ibi
        self.time_s = self.t0 + np.arange(len(self.angles)) / self.fps
        self.bar_phase, self.beat_time = beat_fields(
            self.time_s, b, self.beat_in_bar, np.full(len(b), self.meter), self.bpm,
            beats[ref] + (k - ref) * ibi)
        self.labels = np.asarray(motion.labels).astype(str)
        self.beat_start = beat_starts(b, half_frame(self.bpm, self.fps))
        # the beat a frame announces (it may be the next one): its time on the song's beats
        ks = np.maximum(self.beat_start, 0)
        kr = np.clip(ks, 0, n - 1)
        edge = np.where(ks < 0, beats[1] - beats[0], beats[-1] - beats[-2])
        self.beat_start_time = np.where(self.beat_start >= 0, beats[kr] + (ks - kr) * edge,
                                        np.nan)
        self.beat_start_bib = np.where(self.beat_start >= 0,
                                       (bib[kr] - 1 + (ks - kr)) % self.meter + 1, 0)
        self.figure_start = figure_starts(self.labels)
        self._cache: tuple[int, Kinematics] | None = None

    @classmethod
    def from_song(cls, motion, song, model) -> MotionSource:
        """The frames of ``motion`` danced to ``song`` (a SongAnalysis) with ``model``."""
        meter = model.meters.get(song.style) or int(np.max(song.beat_in_bar))
        return cls(motion, model.skeleton(), song.beats, song.beat_in_bar, song.style, meter)

    def _block(self, b: int) -> Kinematics:
        if self._cache is None or self._cache[0] != b:
            self._cache = (b, Kinematics(self.skeleton,
                                         self.angles[b * self.block:(b + 1) * self.block]))
        return self._cache[1]

    def frame(self, i: int) -> Frame:
        i = int(i)
        if not 0 <= i < len(self.angles):
            raise IndexError(f"frame {i} outside 0..{len(self.angles) - 1}")
        kin = self._block(i // self.block)
        k = int(self.beat_start[i])
        return Frame(i, self.t0 + i / self.fps, self.angles[i], kin, i % self.block,
                     str(self.labels[i]), float(self.motion.beat[i]), int(self.beat_in_bar[i]),
                     float(self.bar_phase[i]), self.meter, float(self.bpm[i]),
                     float(self.beat_time[i]), self.style, self.fps,
                     k if k >= 0 else None, bool(self.figure_start[i]),
                     beat_start_time=float(self.beat_start_time[i]),
                     beat_start_bib=int(self.beat_start_bib[i]))

    def __len__(self) -> int:
        return len(self.angles)

    def __iter__(self):
        return (self.frame(i) for i in range(len(self.angles)))
