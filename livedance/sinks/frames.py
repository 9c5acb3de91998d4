"""Frames from poses one at a time: fast forward kinematics and a :class:`FrameBuilder`.

A live source produces one pose per output frame; :func:`fast_fk` gives the positions and the
world and local rotations of one (or a few) in a fraction of a millisecond (numpy Euler
rotations grouped by order, the tree walked one depth level at a time, in
:class:`~livedance.motion.skeleton.Skeleton`; ``bench/sinks.py``).  :class:`FrameBuilder`
turns ``(time, pose, beat, figure…)`` into the :class:`~livedance.sinks.base.Frame` every sink
takes.
"""

from __future__ import annotations

import numpy as np

from livedance.sinks.base import Frame


def fast_fk(sk, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose frames ``(n, n_dof)`` (or one ``(n_dof,)``) → joint world positions ``(n, J, 3)``,
    world rotations ``(n, J, 3, 3)`` and local rotations ``(n, J, 3, 3)`` — what every sink
    needs of a pose, from :meth:`~livedance.motion.skeleton.Skeleton.split` and
    :meth:`~livedance.motion.skeleton.Skeleton.fk_matrices` (numpy Euler rotations grouped by
    order, the tree walked one depth level at a time)."""
    a = np.atleast_2d(np.asarray(angles, dtype=float))
    root, local = sk.split(a)
    pos, world = sk.fk_matrices(root, local, return_rotations=True)
    return pos, world, local


class FrameBuilder:
    """Build :class:`Frame` s from poses as they are produced (a live source).

    ``skeleton``; ``fps`` the output rate; ``meter`` beats per bar (used when a pose comes
    without one).  :meth:`build` computes the FK of one pose; the beat fields follow the
    conventions of :class:`~livedance.sinks.player.MotionSource`.
    """

    def __init__(self, skeleton, fps: float = 60.0, meter: int = 4):
        self.skeleton, self.fps, self.meter = skeleton, float(fps), int(meter)

    def build(self, index: int, time_s: float, angles: np.ndarray, label: str, beat: float,
              beat_in_bar: int, bpm: float, style: str, beat_time: float | None = None,
              meter: int | None = None) -> Frame:
        """One frame; ``beat_time`` defaults to the time the current beat began at ``bpm``."""
        a = np.asarray(angles, dtype=float)
        return self._frame(index, time_s, a, fast_fk(self.skeleton, a), 0, label, beat,
                           beat_in_bar, bpm, style, beat_time, meter)

    def build_many(self, first: int, rows: list[tuple]) -> list[Frame]:
        """Frames ``first, first + 1, …`` of ``rows`` = ``(time_s, angles, label, beat,
        beat_in_bar, bpm, style, meter)``: one forward-kinematics call for all of them (what a
        live source produces per audio block)."""
        if not rows:
            return []
        A = np.array([r[1] for r in rows], dtype=float)
        fk = fast_fk(self.skeleton, A)
        return [self._frame(first + i, t, A[i], fk, i, lab, b, bib, bpm, st, None, m)
                for i, (t, _, lab, b, bib, bpm, st, m) in enumerate(rows)]

    def _frame(self, index, time_s, a, fk, i, label, beat, beat_in_bar, bpm, style, beat_time,
               meter) -> Frame:
        pos, world, local = fk
        meter = int(meter or self.meter)
        k = np.floor(beat + 1e-6)
        frac = min(max(beat - k, 0.0), 1.0) if np.isfinite(beat) else 0.0
        if beat_time is None:
            beat_time = time_s - frac * 60.0 / bpm if bpm > 0 else time_s
        bib = int(beat_in_bar)
        phase = ((max(bib, 1) - 1) + frac) / meter
        return Frame(int(index), float(time_s), a, pos[i], world[i], local[i], str(label),
                     float(beat), bib, float(phase), meter, float(bpm), float(beat_time),
                     str(style), self.fps)
