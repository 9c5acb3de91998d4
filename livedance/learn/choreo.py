"""Choreography model C (thesis §6.2.3): smoothed figure n-gram, initial distribution, durations.

The bigram ``a_ij = P(d_t = l_j | d_{t-1} = l_i)`` and ``π_i = P(d_1 = l_i)`` are relative
frequencies interpolated with the style's unigram (so unseen but same-style successions keep a
small probability and other styles' figures essentially none).  Because figures here last
2–16 beats, C also holds ``P(n_beats | figure)`` (add-``duration_alpha`` smoothed over the
style's observed lengths).  Higher orders (``order=3``) keep trigram counts for token passing.
"""

from __future__ import annotations

import numpy as np


class ChoreographyModel:
    """Figure n-gram + durations over ``labels_`` (all styles; decoding restricts to one).

    Parameters
    ----------
    order: n-gram order (2 = bigram; 3 adds trigram counts used by token-passing decoding).
    alpha: interpolation mass of the unigram in the smoothed n-gram (pseudo-counts).
    duration_alpha: pseudo-count per (figure, allowed length) pair.
    min_beats, max_beats: lengths a figure may take when decoding.

    Fitted: ``labels_``, ``style_of_`` (label → style), ``log_trans_ (N, N)``, ``log_init_ (N,)``,
    ``durations_`` (allowed lengths in beats), ``log_dur_ (N, D)``, ``trigrams_ (K, 4)`` int
    rows ``(i, j, k, count)``.
    """

    def __init__(self, order: int = 2, alpha: float = 0.5, duration_alpha: float = 0.2,
                 min_beats: int = 2, max_beats: int = 16):
        if order not in (2, 3):
            raise ValueError("order must be 2 or 3")
        self.order = order
        self.alpha = alpha
        self.duration_alpha = duration_alpha
        self.min_beats = min_beats
        self.max_beats = max_beats

    def fit(self, sequences: list[list[tuple[str, int]]], styles: list[str]) -> ChoreographyModel:
        """``sequences[k]``: ``(label, n_beats)`` of performance ``k`` in order; ``styles[k]``."""
        labels = sorted({lab for seq in sequences for lab, _ in seq})
        N = len(labels)
        pos = {lab: i for i, lab in enumerate(labels)}
        style_of: dict[str, str] = {}
        for seq, st in zip(sequences, styles, strict=False):
            for lab, _ in seq:
                style_of.setdefault(lab, st)
        big = np.zeros((N, N))
        uni = np.zeros(N)
        init = np.zeros(N)
        durs = sorted({n for seq in sequences for _, n in seq
                       if self.min_beats <= n <= self.max_beats})
        dpos = {n: i for i, n in enumerate(durs)}
        dcount = np.zeros((N, len(durs)))
        tri: dict[tuple[int, int, int], int] = {}
        for seq in sequences:
            idx = [pos[lab] for lab, _ in seq]
            if not idx:
                continue
            init[idx[0]] += 1
            for lab_i, (_, n) in zip(idx, seq, strict=False):
                uni[lab_i] += 1
                if n in dpos:
                    dcount[lab_i, dpos[n]] += 1
            for a, b in zip(idx[:-1], idx[1:], strict=False):
                big[a, b] += 1
            for a, b, c in zip(idx[:-2], idx[1:-1], idx[2:], strict=False):
                tri[(a, b, c)] = tri.get((a, b, c), 0) + 1
        # style unigram (each label's probability within its own style)
        style_arr = np.array([style_of[lab] for lab in labels])
        p_uni = np.zeros(N)
        for st in set(style_arr):
            m = style_arr == st
            p_uni[m] = (uni[m] + 0.5) / (uni[m] + 0.5).sum()
        same = style_arr[:, None] == style_arr[None, :]
        prior = np.where(same, p_uni[None, :], 1e-9)
        prior /= prior.sum(axis=1, keepdims=True)
        trans = (big + self.alpha * prior) / (big.sum(axis=1, keepdims=True) + self.alpha)
        init_p = np.zeros(N)
        for st in set(style_arr):
            m = style_arr == st
            init_p[m] = (init[m] + self.alpha * p_uni[m]) / (init[m].sum() + self.alpha)
        init_p /= init_p.sum()
        # durations: each label over its style's observed lengths
        allowed = np.zeros((N, len(durs)), dtype=bool)
        for st in set(style_arr):
            m = style_arr == st
            allowed[m] = dcount[m].sum(axis=0) > 0
        dur = np.where(allowed, dcount + self.duration_alpha, 0.0)
        empty = dur.sum(axis=1) == 0
        dur[empty] = 1.0
        dur /= dur.sum(axis=1, keepdims=True)
        with np.errstate(divide="ignore"):
            self.log_trans_ = np.log(trans)
            self.log_init_ = np.log(init_p)
            self.log_dur_ = np.log(dur)
        self.labels_ = labels
        self.style_of_ = style_of
        self.durations_ = np.array(durs, dtype=int)
        self.unigram_ = p_uni
        self.trigrams_ = np.array([[a, b, c, n] for (a, b, c), n in sorted(tri.items())],
                                  dtype=np.int64).reshape(-1, 4)
        self.bigram_counts_ = big
        return self

    def index(self, labels: list[str]) -> np.ndarray:
        pos = {lab: i for i, lab in enumerate(self.labels_)}
        return np.array([pos[lab] for lab in labels], dtype=int)

    def style_labels(self, style: str) -> list[str]:
        return [lab for lab in self.labels_ if self.style_of_.get(lab) == style]

    def trigram_log_prob(self) -> dict[tuple[int, int], tuple[np.ndarray, np.ndarray, float]]:
        """``(i, j) → (next indices, counts, total)`` for interpolated trigram scoring."""
        out: dict[tuple[int, int], list] = {}
        for a, b, c, n in self.trigrams_:
            out.setdefault((int(a), int(b)), [[], []])
            out[(int(a), int(b))][0].append(int(c))
            out[(int(a), int(b))][1].append(float(n))
        return {k: (np.array(v[0]), np.array(v[1]), float(sum(v[1]))) for k, v in out.items()}

    def log_trigram(self, idx: np.ndarray, log_trans: np.ndarray, log_init: np.ndarray,
                    beta: float = 1.0) -> np.ndarray:
        """Interpolated trigram over labels ``idx`` → ``(N+1, N+1, N)`` (index N = start).

        ``P(k | h, i) = (c(h,i,k) + β a(i,k)) / (c(h,i) + β)`` with the (restricted) bigram
        ``a = exp(log_trans)``; ``[N, N] = log_init``, ``[N, i] = log_trans[i]``.
        """
        N = len(idx)
        pos = {int(g): n for n, g in enumerate(idx)}
        A = np.exp(log_trans)
        C = np.zeros((N, N, N))
        for a, b, c, n in self.trigrams_:
            if int(a) in pos and int(b) in pos and int(c) in pos:
                C[pos[int(a)], pos[int(b)], pos[int(c)]] += n
        P = (C + beta * A[None, :, :]) / (C.sum(axis=2, keepdims=True) + beta)
        out = np.full((N + 1, N + 1, N), -np.inf)
        with np.errstate(divide="ignore"):
            out[:N, :N] = np.log(P)
        out[N, :N] = log_trans
        out[N, N] = log_init
        return out

    def sequence_log_prob(self, labels: list[str]) -> float:
        """log P of a label sequence under the bigram (with the initial distribution)."""
        idx = self.index(labels)
        if len(idx) == 0:
            return 0.0
        return float(self.log_init_[idx[0]] + self.log_trans_[idx[:-1], idx[1:]].sum())
