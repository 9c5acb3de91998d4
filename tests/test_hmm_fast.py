"""The fast HMM scoring (log_sum_exp, span_logliks) against scipy's logsumexp, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logsumexp

from livedance.learn.hmm import LeftToRightHMM, log_sum_exp, span_logliks


def _bits_equal(x, y) -> bool:
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    return x.shape == y.shape and np.array_equal(x.view(np.uint64), y.view(np.uint64))


def _reference_spans(logB, logA, logpi, last, starts, max_len, any_state=False):
    """The straightforward forward recursion over all starts and all ``(P, P)`` transitions,
    with scipy's logsumexp (span_logliks as it was)."""
    T = logB.shape[0]
    starts = np.asarray(starts, dtype=int)
    S, L = len(starts), logA.shape[0]
    out = np.full((S, L, max_len), -np.inf)
    anyo = np.full((S, L, max_len), -np.inf)
    if S and max_len:
        alpha = logpi[None] + logB[np.clip(starts, 0, T - 1)]
        rows, lab = np.arange(S)[:, None], np.arange(L)[None, :]
        valid = starts < T
        out[:, :, 0] = np.where(valid[:, None], alpha[rows, lab, last[None, :]], -np.inf)
        anyo[:, :, 0] = np.where(valid[:, None], logsumexp(alpha, axis=2), -np.inf)
        for k in range(1, max_len):
            t = starts + k
            ok = t < T
            if not ok.any():
                break
            alpha = (logsumexp(alpha[:, :, :, None] + logA[None], axis=2)
                     + logB[np.minimum(t, T - 1)])
            out[:, :, k] = np.where(ok[:, None], alpha[rows, lab, last[None, :]], -np.inf)
            anyo[:, :, k] = np.where(ok[:, None], logsumexp(alpha, axis=2), -np.inf)
    return (out, anyo) if any_state else out


@pytest.mark.parametrize("seed", range(4))
def test_log_sum_exp_is_scipys_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    for trial in range(150):
        shape = tuple(int(n) for n in rng.integers(1, 8, size=rng.integers(1, 5)))
        a = rng.normal(0.0, rng.choice([0.1, 1.0, 50.0, 800.0]), shape)
        r = rng.random(shape)
        a[r < 0.4] = -np.inf
        if trial % 3 == 0:
            a = np.round(a)  # ties for the maximum
        if trial % 5 == 0:
            a[r > 0.97] = np.inf
        if trial % 7 == 0:
            a[(r > 0.9) & (r < 0.93)] = np.nan
        if trial % 11 == 0:
            a[..., 0] = -np.inf  # whole -inf slices along the last axis
        axis = int(rng.integers(0, len(shape)))
        with np.errstate(all="ignore"):
            assert _bits_equal(log_sum_exp(a, axis), logsumexp(a, axis=axis)), (shape, axis)
    a = np.full((3, 4, 5), -np.inf)
    assert _bits_equal(log_sum_exp(a, 1), logsumexp(a, axis=1))  # all -inf: -inf


@pytest.mark.parametrize("width", [1, 2, 3, None])  # None: a dense transition matrix
def test_span_logliks_is_the_reference_bit_for_bit(width):
    rng = np.random.default_rng(7)
    for trial in range(60):
        L, P, T = int(rng.integers(1, 6)), int(rng.integers(1, 8)), int(rng.integers(1, 40))
        logA = rng.normal(-1.0, 2.0, (L, P, P))
        if width is not None:  # left-to-right: stay, next (and next-but-one)
            i, j = np.indices((P, P))
            logA[:, (j < i) | (j - i >= width)] = -np.inf
        logA[rng.random((L, P, P)) < 0.1] = -np.inf
        logpi = np.full((L, P), -np.inf)
        logpi[:, 0] = 0.0
        logB = rng.normal(-5.0, 5.0, (T, L, P))
        logB[rng.random(logB.shape) < 0.2] = -np.inf  # padded or impossible states
        if trial % 4 == 0:
            logB = np.round(logB)  # ties
        if trial % 9 == 0:
            logB[rng.random(logB.shape) < 0.02] = np.nan
        if trial % 10 == 0:
            logB[rng.random(logB.shape) < 0.02] = np.inf
        last = rng.integers(0, P, L)
        starts = rng.integers(0, T + 5, int(rng.integers(0, 12)))  # duplicates, past the end
        max_len = int(rng.integers(0, T + 8))
        with np.errstate(all="ignore"):
            got = span_logliks(logB, logA, logpi, last, starts, max_len, any_state=True)
            want = _reference_spans(logB, logA, logpi, last, starts, max_len, any_state=True)
            assert _bits_equal(got[0], want[0]) and _bits_equal(got[1], want[1]), trial
            assert _bits_equal(span_logliks(logB, logA, logpi, last, starts, max_len),
                               want[0])


def test_hmm_scores_unchanged_by_log_sum_exp():
    rng = np.random.default_rng(3)
    X = np.concatenate([rng.normal(3 * k, 1.0, (20, 3)) for k in range(3)])
    m = LeftToRightHMM(3, "gmm", n_mix=2, skip=True, n_iter=3).fit([X])
    d = X.shape[1]
    q = ((X[:, None, None, :] - m.means_[None]) ** 2 / m.covars_[None]).sum(-1)
    comp = -0.5 * (d * np.log(2 * np.pi) + np.log(m.covars_).sum(-1)[None] + q)
    comp = comp + np.log(np.maximum(m.weights_, 1e-300))[None]
    assert np.allclose(m.frame_loglik(X), logsumexp(comp, axis=2), rtol=1e-12)
    with np.errstate(divide="ignore"):
        alpha = np.log(m.startprob_) + m.frame_loglik(X)[0]
        logA = np.log(m.transmat_)
    for b in m.frame_loglik(X)[1:]:
        alpha = logsumexp(alpha[:, None] + logA, axis=0) + b
    assert _bits_equal(m.score(X), logsumexp(alpha))
    assert _bits_equal(m.score_end(X), alpha[-1])
