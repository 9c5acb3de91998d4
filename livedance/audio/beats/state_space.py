"""The bar pointer's state space: (meter, beat in bar, tempo, position in beat).

After Krebs, Böck & Widmer (2015): tempo is a beat interval of ``N`` frames (log-spaced integers
between ``min_bpm`` and ``max_bpm``), the position counts the frames since the beat.  States of
one (meter, beat, tempo) are contiguous, position 0 first, so that advancing every position by
one frame is a shift of the state vector by one (:mod:`livedance.audio.beats.transition`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BarStateSpace"]


class BarStateSpace:
    """States of the bar pointer, laid out so that positions of one (meter, beat, tempo) are
    contiguous.

    Parameters
    ----------
    fps : float
        Frame rate of the observations (frames/s).
    min_bpm, max_bpm : float
        Tempo range (beats per minute).
    n_tempi : int or None
        Number of tempi at most (log-spaced beat intervals); ``None``: every integer interval.
    meters : tuple of int
        Beats per bar of the meters modelled.

    Attributes
    ----------
    meter, beat, tempo, pos, since_bar : ndarray, shape (n_states,), int
        Meter, 0-based beat in bar, index into ``intervals``, frames since the beat and frames
        since the bar line of every state.
    intervals : ndarray, shape (n_tempi,), int
        Beat intervals (frames).
    first, last : dict of int to ndarray, shape (m, n_tempi), int
        Per meter ``m``: state index of position 0 / of the last position of every beat at
        every tempo.
    nonfirst : ndarray, int
        States with position > 0.
    interval_of_state : ndarray, shape (n_states,), int
        Beat interval (frames) of every state.
    n_states : int
    """

    def __init__(self, fps: float, min_bpm: float, max_bpm: float, n_tempi: int | None,
                 meters: tuple[int, ...] = (3, 4)):
        lo = int(np.ceil(60.0 * fps / max_bpm))
        hi = int(np.floor(60.0 * fps / min_bpm))
        iv = np.arange(lo, hi + 1)
        if n_tempi is not None and n_tempi < len(iv):
            iv = np.unique(np.round(np.geomspace(lo, hi, n_tempi)).astype(int))
        self.fps = fps
        self.intervals = iv
        self.meters = tuple(meters)
        K = len(iv)
        meter, beat, tempo, pos, since = [], [], [], [], []
        self.first: dict[int, np.ndarray] = {}
        self.last: dict[int, np.ndarray] = {}
        off = 0
        for m in self.meters:
            first = np.zeros((m, K), dtype=np.int64)
            last = np.zeros((m, K), dtype=np.int64)
            for b in range(m):
                for k, n in enumerate(iv):
                    first[b, k] = off
                    last[b, k] = off + n - 1
                    meter.append(np.full(n, m))
                    beat.append(np.full(n, b))
                    tempo.append(np.full(n, k))
                    pos.append(np.arange(n))
                    since.append(b * n + np.arange(n))
                    off += n
            self.first[m] = first
            self.last[m] = last
        self.meter = np.concatenate(meter)
        self.beat = np.concatenate(beat)
        self.tempo = np.concatenate(tempo)
        self.pos = np.concatenate(pos)
        self.since_bar = np.concatenate(since)
        self.n_states = off
        self.nonfirst = np.nonzero(self.pos > 0)[0]
        self.interval_of_state = iv[self.tempo]

    def bpm(self, tempo_index) -> np.ndarray:
        """Tempo (BPM) of tempo indices ``tempo_index`` (int or ndarray of int)."""
        return 60.0 * self.fps / self.intervals[tempo_index]
