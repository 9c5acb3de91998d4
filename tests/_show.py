"""A frame source with a known beat grid (tempo changes, a pause without beats) for the show
sinks' tests, and a sink that records what each frame was and when it was sent."""

from __future__ import annotations

import time

import numpy as np

from livedance.frames import FrameBuilder, StopPlayback
from livedance.motion.skeleton import canonical_skeleton
from livedance.sinks.base import Sink


class GridSource:
    """Frames at ``fps`` over beats at ``times`` (s): the beat index is interpolated between
    the beats (the exact dance clock of that grid), 4/4 with beat 0 a downbeat; from
    ``pause_at`` (s) on no beat is followed.  ``n_frames`` frames in all."""

    def __init__(self, times, seconds: float, fps: float = 60.0, meter: int = 4,
                 pause_at: float | None = None, t0: float = 0.0, events=None):
        self.times = np.asarray(times, float)
        self.fps, self.t0, self.meter = float(fps), float(t0), int(meter)
        self.skeleton = canonical_skeleton()
        n = int(round(seconds * fps))
        self.n_frames = n
        t = t0 + np.arange(n) / fps
        k = np.arange(len(self.times))
        beat = np.interp(t, self.times, k, left=np.nan, right=np.nan)
        ibi = np.diff(self.times)
        j = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(ibi) - 1)
        bpm = 60.0 / ibi[j]
        on = np.isfinite(beat)
        if pause_at is not None:
            on &= t < pause_at
        beat = np.where(on, beat, -1.0)
        bpm = np.where(on, bpm, 0.0)
        kk = np.floor(np.maximum(beat, 0) + 1e-9).astype(int)
        bib = np.where(on, kk % meter + 1, 1)
        bt = np.where(on, self.times[np.clip(kk, 0, len(self.times) - 1)], t)
        sk = self.skeleton
        rng = np.random.default_rng(0)
        a = sk.zero_pose(n) + 0.1 * np.sin(2 * np.pi * 0.5 * t[:, None]
                                           + rng.uniform(0, 6, sk.n_dof))
        labels = np.array([f"C-{1 + int(x // 2)}" if x >= 0 else "" for x in beat])
        ev = [()] * n
        for i, e in (events or {}).items():
            ev[i] = tuple(e)
        self.frames = FrameBuilder(sk, fps, meter).build(
            t, a, labels, beat, bib, bpm, ["C"] * n, beat_time=bt, events=ev)

    def frame(self, i: int):
        if i >= self.n_frames:
            raise StopPlayback
        return self.frames[i]


class Record(Sink):
    """Keeps ``(frame, time.time() at send)`` of every frame sent."""

    def __init__(self):
        self.got = []

    def send(self, frame):
        self.got.append((frame, time.time()))
