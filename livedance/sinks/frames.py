"""Frames from poses one at a time: fast forward kinematics and a :class:`FrameBuilder`.

A live source produces one pose per output frame; :meth:`Skeleton.fk` on a single frame costs
~0.5 ms (one scipy Euler conversion per joint).  :func:`fast_fk` builds every joint's Euler
rotation at once from elementary rotations (numpy, batched over frames and joints) and walks
the tree one depth level at a time (8 batched products for the 24 joints): the same result to
rounding, several times faster for one frame (``bench/sinks.py``).  :class:`FrameBuilder`
turns ``(time, pose, beat, figure…)`` into the :class:`~livedance.sinks.base.Frame` every sink
takes.
"""

from __future__ import annotations

import numpy as np

from livedance.sinks.base import Frame


class _Kinematics:
    """Per-skeleton index tables for :func:`fast_fk` (cached on the skeleton's identity)."""

    def __init__(self, sk):
        self.rot = np.asarray(sk.rot_joints, int)
        axes = np.array([["XYZ".index(c) for c in sk.orders[j]] for j in self.rot], int)
        K = len(self.rot)
        kk, pp = np.meshgrid(np.arange(K), np.arange(3), indexing="ij")
        i, j, k = axes, (axes + 1) % 3, (axes + 2) % 3
        self.idx = (kk.ravel(), pp.ravel(), i.ravel(), j.ravel(), k.ravel())
        self.parents, self.offsets, self.n = sk.parents, sk.offsets, sk.n_joints
        depth = np.zeros(sk.n_joints, int)
        for jj in range(1, sk.n_joints):
            depth[jj] = depth[sk.parents[jj]] + 1
        # joints by depth: one batched product per level of the tree instead of per joint
        self.levels = [(np.flatnonzero(depth == d), sk.parents[depth == d])
                       for d in range(1, depth.max() + 1)]


_CACHE: dict[int, tuple[object, _Kinematics]] = {}


def _tables(sk) -> _Kinematics:
    hit = _CACHE.get(id(sk))
    if hit is None or hit[0] is not sk:
        hit = (sk, _Kinematics(sk))
        _CACHE[id(sk)] = hit
    return hit[1]


def fast_fk(sk, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose frames ``(n, n_dof)`` (or one ``(n_dof,)``) → joint world positions ``(n, J, 3)``,
    world rotations ``(n, J, 3, 3)`` and local rotations ``(n, J, 3, 3)``, as
    :meth:`~livedance.motion.skeleton.Skeleton.fk`/``split`` give them."""
    a = np.atleast_2d(np.asarray(angles, dtype=float))
    if a.shape[-1] != sk.n_dof:
        raise ValueError(f"expected {sk.n_dof} values per frame, got {a.shape[-1]}")
    t = _tables(sk)
    n, K = len(a), len(t.rot)
    th = a[:, 3:].reshape(n, K, 3)
    c, s = np.cos(th), np.sin(th)
    kk, pp, i, j, k = t.idx
    E = np.zeros((n, K, 3, 3, 3))
    E[:, kk, pp, i, i] = 1.0
    E[:, kk, pp, j, j] = c[:, kk, pp]
    E[:, kk, pp, k, k] = c[:, kk, pp]
    E[:, kk, pp, j, k] = -s[:, kk, pp]
    E[:, kk, pp, k, j] = s[:, kk, pp]
    R = E[:, :, 0] @ E[:, :, 1] @ E[:, :, 2]
    local = np.broadcast_to(np.eye(3), (n, t.n, 3, 3)).copy()
    local[:, t.rot] = R
    world = np.empty_like(local)
    pos = np.empty((n, t.n, 3))
    world[:, 0], pos[:, 0] = local[:, 0], a[:, :3]
    for js, ps in t.levels:
        wp = world[:, ps]
        world[:, js] = wp @ local[:, js]
        pos[:, js] = pos[:, ps] + np.einsum("njab,jb->nja", wp, t.offsets[js])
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
        pos, world, local = fast_fk(self.skeleton, a)
        meter = int(meter or self.meter)
        k = np.floor(beat + 1e-6)
        frac = min(max(beat - k, 0.0), 1.0) if np.isfinite(beat) else 0.0
        if beat_time is None:
            beat_time = time_s - frac * 60.0 / bpm if bpm > 0 else time_s
        bib = int(beat_in_bar)
        phase = ((max(bib, 1) - 1) + frac) / meter
        return Frame(int(index), float(time_s), a, pos[0], world[0], local[0], str(label),
                     float(beat), bib, float(phase), meter, float(bpm), float(beat_time),
                     str(style), self.fps)
