"""The bar pointer's transitions: a shift by one position, and at beat boundaries a small
``tempi x tempi`` tempo matrix and the beat-to-beat (and meter) sources.

The position advances one frame per frame; only when it wraps onto the next beat may the tempo
change (probability ``exp(-lambda |N/N' - 1|)``, plus a small floor so that a sudden tempo step
can be followed, times an optional log-normal preference for tempi near 120 BPM) and, at a bar
line, the meter (``meter_change``).  So one step costs ``O(states)``: a shift plus, for the first
state of every beat, a ``(beats, K) x (K, K)`` product.
"""

from __future__ import annotations

import numpy as np

from livedance.audio.beats.state_space import BarStateSpace

__all__ = ["BarTransitionModel", "tempo_transition"]


def tempo_transition(intervals: np.ndarray, lam: float, floor: float) -> np.ndarray:
    """Row-stochastic tempo change matrix at a beat boundary.

    Parameters
    ----------
    intervals : ndarray, shape (K,)
        Beat intervals (frames).
    lam : float
        ``lambda`` of ``exp(-lambda |N'/N - 1|)``.
    floor : float
        Probability mass spread uniformly over all tempi.

    Returns
    -------
    T : ndarray, shape (K, K)
        ``T[i, j]``: probability of tempo ``j`` after a beat at tempo ``i``.
    """
    ratio = intervals[None, :] / intervals[:, None]
    T = np.exp(-lam * np.abs(ratio - 1.0))
    T /= T.sum(axis=1, keepdims=True)
    T = (1.0 - floor) * T + floor / len(intervals)
    return T


class BarTransitionModel:
    """Transitions of a :class:`~livedance.audio.beats.state_space.BarStateSpace`.

    Parameters
    ----------
    space : BarStateSpace
    transition_lambda : float
        Tempo change ``lambda`` (:func:`tempo_transition`).
    tempo_floor : float
        Tempo change floor (:func:`tempo_transition`).
    tempo_prior : float
        Strength of a log-normal preference for tempi near 120 BPM at every beat (0: none).
    meter_change : float
        Probability of a meter change at a bar line.

    Attributes
    ----------
    T : ndarray, shape (K, K)
        Tempo matrix at a beat boundary (times the tempo preference).
    first_all, last_all : ndarray, shape (n_beats_total, K), int
        First / last state of every beat of every meter (meters in ``space.meters`` order).
    M : ndarray, shape (n_beats_total, n_beats_total)
        Beat-to-beat source matrix: beat ``b - 1`` feeds beat ``b``; a bar's first beat is fed
        by its meter's last beat (``1 - meter_change``) and the other meters' last beats.
    src : ndarray, shape (n_beats_total,), int
        The one source beat of every beat (Viterbi: no meter change within a piece).
    """

    def __init__(self, space: BarStateSpace, transition_lambda: float, tempo_floor: float,
                 tempo_prior: float = 0.0, meter_change: float = 1e-6):
        self.space = space
        self.meters = space.meters
        self.meter_change = meter_change
        T = tempo_transition(space.intervals, transition_lambda, tempo_floor)
        if tempo_prior > 0:
            # log-normal preference for tempi near 120 BPM, applied at every beat
            bpm = space.bpm(np.arange(len(space.intervals)))
            w = np.exp(-0.5 * tempo_prior * np.log2(bpm / 120.0) ** 2)
            T = T * w[None, :]
        self.T = T
        self._build_beat_sources()

    def _build_beat_sources(self) -> None:
        """Stack the first/last states of every beat of every meter and the beat-to-beat
        source matrix ``M`` (see the class docstring)."""
        sp = self.space
        self.first_all = np.concatenate([sp.first[m] for m in self.meters])
        self.last_all = np.concatenate([sp.last[m] for m in self.meters])
        nb = len(self.first_all)
        M = np.zeros((nb, nb))
        src = np.zeros(nb, dtype=np.int64)
        row = 0
        bar_ends = []
        for m in self.meters:
            bar_ends.append(row + m - 1)
            row += m
        row = 0
        for mi, m in enumerate(self.meters):
            for b in range(m):
                r = row + b
                if b > 0:
                    M[r, r - 1] = 1.0
                    src[r] = r - 1
                else:
                    own = bar_ends[mi]
                    src[r] = own
                    others = [e for j, e in enumerate(bar_ends) if j != mi]
                    eps = self.meter_change if others else 0.0
                    M[r, own] = 1.0 - eps
                    for e in others:
                        M[r, e] = eps / len(others)
            row += m
        self.M = M
        self.src = src

    def forward_step(self, a: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """One prediction step of the forward filter (sum-product).

        States are laid out beat by beat with position 0 first, so the advance by one
        position is a shift by one; every first state is then overwritten by the beat
        boundary transition.

        Parameters
        ----------
        a : ndarray, shape (n_states,)
            Posterior (unnormalised) after the previous frame.
        out : ndarray, shape (n_states,), optional
            Where to write the prediction (not ``a``).

        Returns
        -------
        ndarray, shape (n_states,)
            The prediction (``out`` if given).
        """
        new = np.empty_like(a) if out is None else out
        new[1:] = a[:-1]
        new[self.first_all] = self.M @ a[self.last_all] @ self.T
        return new

    def viterbi_step(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One max-product step.

        Parameters
        ----------
        d : ndarray, shape (n_states,)
            Best-path scores after the previous frame.

        Returns
        -------
        new : ndarray, shape (n_states,)
            Best-path scores of the prediction.
        arg : ndarray, shape (n_beats_total, K), int
            The arg-max source tempo of every first state.
        """
        new = np.empty_like(d)
        new[self.space.nonfirst] = d[self.space.nonfirst - 1]
        lasts = d[self.last_all][self.src]  # (nb, K_from)
        cand = lasts[:, :, None] * self.T[None, :, :]
        arg = cand.argmax(axis=1)
        new[self.first_all] = np.take_along_axis(cand, arg[:, None, :], axis=1)[:, 0, :]
        return new, arg
