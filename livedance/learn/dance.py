"""Dance-figure models H^d (thesis §6.2.1, §5.3, §6.1.3, §6.3.2).

One left-to-right HMM per figure with a single full-covariance Gaussian per state, trained on
the figure's motion feature frames ``(n_frames, d)`` from all its takes.  The number of states
is picked where the average training log-likelihood per frame starts to saturate (§5.3): the
knee of the curve (:func:`saturation_point`).  The mean trajectory of a figure is the average
of its takes after linear time-normalisation to their median length (§6.1.3).
"""

from __future__ import annotations

import numpy as np

from livedance.learn.hmm import LeftToRightHMM
from livedance.motion.generate import resample_rows


def mean_trajectory(takes: list[np.ndarray], n: int | None = None) -> np.ndarray:
    """Average of ``takes`` (each ``(n_i, d)``) time-normalised to ``n`` frames (median n_i)."""
    if n is None:
        n = int(np.median([len(t) for t in takes]))
    return np.mean([resample_rows(np.asarray(t, dtype=np.float64), n) for t in takes], axis=0)


def saturation_point(n: np.ndarray, ll: np.ndarray, saturation: float = 0.9,
                     min_knee: float = 0.05) -> int:
    """Index of the candidate where the log-likelihood curve ``ll(n)`` starts to saturate.

    The knee (Kneedle): with both axes scaled to [0, 1], the point furthest above the chord
    from the first to the last candidate.  When the curve has no knee (that distance below
    ``min_knee``: it grows about linearly or is flat), the smallest candidate reaching
    ``saturation`` of the total gain.
    """
    if len(n) <= 2:
        return int(np.argmax(ll)) if len(n) else 0
    x = (n - n[0]) / max(n[-1] - n[0], 1e-12)
    span = ll.max() - ll[0]
    if span <= 1e-12:
        return 0
    y = (ll - ll[0]) / span
    d = y - x
    if d.max() >= min_knee:
        return int(np.argmax(d))
    return int(np.flatnonzero(y >= saturation - 1e-12)[0])


class DanceFigureModels:
    """H^d: ``label → LeftToRightHMM`` (full covariance) + mean trajectories.

    Parameters
    ----------
    candidates: numbers of states tried per figure.
    saturation: fraction of the log-likelihood gain at which the curve counts as saturated.
    min_covar: variance floor (squared feature units); needed, takes are few and short.

    Fitted: ``labels_``, ``models_``, ``n_states_`` (list), ``curves_ (N, n_candidates)``
    average log-likelihood per frame for each candidate (``nan`` where not tried),
    ``mean_traj_`` (list of ``(L_j, d')`` arrays).
    """

    def __init__(self, candidates: tuple[int, ...] = (2, 3, 4, 6, 8, 10), saturation: float = 0.9,
                 min_covar: float = 1e-3, n_iter: int = 5, random_state: int = 0):
        self.candidates = tuple(candidates)
        self.saturation = saturation
        self.min_covar = min_covar
        self.n_iter = n_iter
        self.random_state = random_state

    def _fit_one(self, seqs: list[np.ndarray]) -> tuple[LeftToRightHMM, int, np.ndarray]:
        shortest = min(len(s) for s in seqs)
        curve = np.full(len(self.candidates), np.nan)
        fitted = {}
        for c, n in enumerate(self.candidates):
            if n > shortest:
                break
            m = LeftToRightHMM(n, emission="gaussian", min_covar=self.min_covar,
                               n_iter=self.n_iter, random_state=self.random_state).fit(seqs)
            frames = sum(len(s) for s in seqs)
            curve[c] = sum(m.score(s) for s in seqs) / frames
            fitted[n] = m
        ok = np.flatnonzero(np.isfinite(curve))
        if len(ok) == 0:
            m = LeftToRightHMM(1, emission="gaussian", min_covar=self.min_covar,
                               n_iter=self.n_iter).fit(seqs)
            return m, 1, curve
        pick = saturation_point(np.array(self.candidates)[ok], curve[ok], self.saturation)
        pick = ok[pick]
        n = self.candidates[pick]
        return fitted[n], n, curve

    def fit(self, features: dict[str, list[np.ndarray]],
            trajectories: dict[str, list[np.ndarray]] | None = None) -> DanceFigureModels:
        """``features[label]``: motion feature arrays of the takes; ``trajectories[label]``: the
        posture arrays to average (defaults to the features)."""
        self.labels_, self.models_, self.n_states_, curves, self.mean_traj_ = [], [], [], [], []
        for label in sorted(features):
            seqs = [np.asarray(s, dtype=np.float64) for s in features[label] if len(s) >= 2]
            if not seqs:
                continue
            m, n, curve = self._fit_one(seqs)
            self.labels_.append(label)
            self.models_.append(m)
            self.n_states_.append(n)
            curves.append(curve)
            src = (trajectories or features)[label]
            self.mean_traj_.append(mean_trajectory(src))
        self.curves_ = np.array(curves).reshape(len(curves), len(self.candidates))
        return self

    def model(self, label: str) -> LeftToRightHMM:
        return self.models_[self.labels_.index(label)]
