"""Choosing the number of patterns M (thesis §4.1, Fig. 4.1).

The thesis' two fitness measures, for every candidate M: α = (1/T) log P(F | Λ) (eq. 4.5),
which grows with M, and β, the mean log-likelihood margin of each segment's best branch over
its second best (eqs. 4.6–4.7), which shrinks as the patterns split into similar ones; M is
taken where the two curves, each normalised to [0, 1] over the candidates, cross.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from livedance.learn.discovery.model import ParallelHMM

__all__ = ["BranchSelection", "crossing", "min_max_normalise", "select_branches"]


@dataclass
class BranchSelection:
    """``candidates (K,)`` M values tried, ``alpha (K,)`` and ``beta (K,)`` (nats per frame,
    eqs. 4.5–4.6), ``best`` the chosen M, ``models`` the fitted model per candidate."""

    candidates: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    best: int
    models: list[ParallelHMM]

    @property
    def model(self) -> ParallelHMM:
        return self.models[int(np.flatnonzero(self.candidates == self.best)[0])]


def min_max_normalise(v: np.ndarray) -> np.ndarray:
    """``v`` ``(K,)`` mapped linearly onto [0, 1] (all zeros when constant)."""
    span = v.max() - v.min()
    return (v - v.min()) / span if span > 0 else np.zeros_like(v)


def crossing(alpha: np.ndarray, beta: np.ndarray) -> int:
    """Index where the min–max normalised α and β curves meet (α rising, β falling): the
    first candidate at which normalised α reaches normalised β, or the nearer of the two
    candidates around the crossing."""
    a = min_max_normalise(np.asarray(alpha, float))
    b = min_max_normalise(np.asarray(beta, float))
    diff = a - b
    over = np.flatnonzero(diff >= 0)
    if len(over) == 0:
        return int(np.argmin(np.abs(diff)))
    k = int(over[0])
    if k > 0 and abs(diff[k - 1]) < abs(diff[k]):
        return k - 1
    return k


def select_branches(streams: list[np.ndarray], candidates=range(2, 9), n_states: int = 8,
                    progress=None, **kw) -> BranchSelection:
    """Fit a :class:`ParallelHMM` for every M in ``candidates`` on ``streams`` and pick M at
    the crossing of the normalised α and β (thesis §4.1, Fig. 4.1).  ``kw``: further
    :class:`ParallelHMM` parameters; ``progress(M)`` is called after each fit."""
    cand = np.array(sorted(set(int(c) for c in candidates)))
    if len(cand) == 0 or cand.min() < 1:
        raise ValueError("candidates must be positive numbers of branches")
    models, alpha, beta = [], [], []
    T = sum(len(X) for X in streams)
    for M in cand:
        h = ParallelHMM(int(M), n_states, **kw).fit(streams)
        Zs = [h.transform(X) for X in streams]
        segs = h.segment_many(Zs, transformed=True)
        alpha.append(sum(s.loglik for s in segs) / T)
        beta.append(sum(h.separation(Z, s, transformed=True) * len(Z)
                        for Z, s in zip(Zs, segs, strict=True)) / T)
        models.append(h)
        if progress:
            progress(int(M))
    alpha_a, beta_a = np.array(alpha), np.array(beta)
    best = int(cand[crossing(alpha_a, beta_a)]) if len(cand) > 1 else int(cand[0])
    return BranchSelection(cand, alpha_a, beta_a, best, models)
