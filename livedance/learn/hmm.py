"""The one left-to-right HMM builder every livedance model uses (thesis Fig. 2.2, §5.1.1, §6.2).

:class:`LeftToRightHMM` trains with hmmlearn (Baum–Welch) and scores with its own vectorised
numpy code, so a fitted model is a handful of arrays that save without pickle
(:meth:`~LeftToRightHMM.to_arrays` / :meth:`~LeftToRightHMM.from_arrays`).

Topology: state ``i`` may stay or go to ``i+1`` (and to ``i+2`` with ``skip=True``); the chain
starts in state 0.  Emissions: one full-covariance Gaussian per state (``emission="gaussian"``,
the dance-figure models) or a mixture of ``n_mix`` diagonal Gaussians (``emission="gmm"``, the
musical-measure and style models).  Initialisation: every training sequence is cut into
``n_states`` equal parts (uniform segmentation); state means/covariances (and, for mixtures,
k-means components) come from those parts, and the self-loop probability from the mean part
length.  ``min_covar`` is added to every variance, so a state seen on few frames stays proper.
"""

from __future__ import annotations

import logging
import warnings

import numpy as np
from scipy.special import logsumexp

_LOG2PI = np.log(2.0 * np.pi)

# hmmlearn logs "Model is not converging" on tiny log-likelihood dips of converged fits
logging.getLogger("hmmlearn.base").setLevel(logging.ERROR)


def left_to_right_transmat(n_states: int, stay: float | np.ndarray = 0.8, skip: bool = False,
                           skip_frac: float = 0.1) -> np.ndarray:
    """Banded transition matrix ``(n, n)``: stay, next (and next-but-one); last state absorbs."""
    stay = np.broadcast_to(np.asarray(stay, dtype=float), (n_states,))
    A = np.zeros((n_states, n_states))
    for i in range(n_states):
        if i == n_states - 1:
            A[i, i] = 1.0
            continue
        A[i, i] = stay[i]
        move = 1.0 - stay[i]
        if skip and i + 2 < n_states:
            A[i, i + 1] = move * (1.0 - skip_frac)
            A[i, i + 2] = move * skip_frac
        else:
            A[i, i + 1] = move
    return A


def kmeans(X: np.ndarray, k: int, rng: np.random.Generator, n_iter: int = 10) -> np.ndarray:
    """Plain Lloyd k-means of rows ``X`` ``(n, d)`` → centres ``(k, d)`` (k-means++ seeding;
    tiny, for initialisation)."""
    n = len(X)
    if n <= k:
        reps = np.resize(np.arange(n), k)
        return X[reps] + 1e-3 * rng.standard_normal((k, X.shape[1]))
    centres = [X[rng.integers(n)]]
    for _ in range(1, k):
        d2 = np.min(((X[:, None, :] - np.asarray(centres)[None]) ** 2).sum(-1), axis=1)
        p = d2 / d2.sum() if d2.sum() > 0 else None
        centres.append(X[rng.choice(n, p=p)])
    C = np.asarray(centres)
    for _ in range(n_iter):
        lab = np.argmin(((X[:, None, :] - C[None]) ** 2).sum(-1), axis=1)
        for j in range(k):
            m = lab == j
            if m.any():
                C[j] = X[m].mean(axis=0)
    return C


_GMM_CLASS = None


def _gmmhmm_class():
    """hmmlearn's GMMHMM without its unconditional k-means ``_init`` (we initialise ourselves;
    the k-means it runs even with ``init_params=""`` dominated training time)."""
    global _GMM_CLASS
    if _GMM_CLASS is None:
        from hmmlearn import hmm

        class _GMMHMM(hmm.GMMHMM):
            def _init(self, X, lengths=None):
                super(hmm.GMMHMM, self)._init(X, lengths=None)
                self._init_covar_priors()
                self._fix_priors_shape()

        _GMM_CLASS = _GMMHMM
    return _GMM_CLASS


class LeftToRightHMM:
    """Left-to-right HMM on continuous frames ``(n_frames, d)``.

    Parameters
    ----------
    n_states: number of emitting states.
    emission: ``"gaussian"`` (one full-covariance Gaussian per state) or ``"gmm"``
        (``n_mix`` diagonal-covariance Gaussians per state).
    skip: allow ``i → i+2`` transitions (musical-measure models, §6.2.2).
    min_covar: floor added to variances (regularisation), in squared feature units.
    n_iter, tol: Baum–Welch iterations and convergence threshold (hmmlearn).

    Fitted attributes: ``startprob_ (n,)``, ``transmat_ (n, n)``, ``weights_ (n, m)``,
    ``means_ (n, m, d)``, ``covars_`` (``(n, m, d, d)`` full or ``(n, m, d)`` diagonal),
    ``n_features_``, ``monitor_`` (hmmlearn's convergence monitor of the last fit).
    """

    def __init__(self, n_states: int = 5, emission: str = "gmm", n_mix: int = 1,
                 skip: bool = False, min_covar: float = 1e-3, n_iter: int = 10,
                 tol: float = 1e-2, random_state: int = 0):
        if emission not in ("gaussian", "gmm"):
            raise ValueError(f"emission must be 'gaussian' or 'gmm', got {emission!r}")
        if n_states < 1:
            raise ValueError("n_states must be >= 1")
        self.n_states = int(n_states)
        self.emission = emission
        self.n_mix = 1 if emission == "gaussian" else int(n_mix)
        self.skip = bool(skip)
        self.min_covar = float(min_covar)
        self.n_iter = int(n_iter)
        self.tol = float(tol)
        self.random_state = random_state

    # --- training -----------------------------------------------------------------------
    @property
    def full(self) -> bool:
        return self.emission == "gaussian"

    def _segments(self, sequences: list[np.ndarray]) -> tuple[list[np.ndarray], float]:
        """Frames of each state under uniform segmentation, and the mean frames per state."""
        n = self.n_states
        parts: list[list[np.ndarray]] = [[] for _ in range(n)]
        for X in sequences:
            edges = np.linspace(0, len(X), n + 1).round().astype(int)
            for i in range(n):
                seg = X[edges[i]:edges[i + 1]]
                if len(seg) == 0:  # sequence shorter than the model: reuse the nearest frame
                    seg = X[min(edges[i], len(X) - 1)][None]
                parts[i].append(seg)
        mean_len = float(np.mean([len(X) for X in sequences])) / n
        return [np.concatenate(p) for p in parts], mean_len

    def _init_params(self, sequences: list[np.ndarray]) -> None:
        parts, mean_len = self._segments(sequences)
        stay = float(np.clip(1.0 - 1.0 / max(mean_len, 1.0), 0.05, 0.99))
        self._params_from_parts(parts, stay, np.concatenate(sequences).var(axis=0))

    @classmethod
    def from_alignment(cls, parts: list[np.ndarray], n_visits: int, **hyper) -> LeftToRightHMM:
        """Segmental (Viterbi) re-estimation: the model whose state ``i`` emits the frames
        ``parts[i] (n_i, d)`` aligned to it, ``n_visits`` sequences having passed through every
        state (no skips), so ``a_ii = 1 - n_visits / n_i``.  ``hyper``: as ``__init__``."""
        model = cls(n_states=len(parts), **hyper)
        if model.skip:
            raise ValueError("from_alignment needs a model without skips")
        if any(len(p) == 0 for p in parts):
            raise ValueError("from_alignment: every state needs at least one aligned frame")
        n = np.array([len(p) for p in parts], dtype=float)
        stay = np.clip(1.0 - n_visits / np.maximum(n, 1.0), 0.01, 0.99)
        model.n_features_ = parts[0].shape[1]
        model._params_from_parts(parts, stay, np.concatenate(parts).var(axis=0))
        model._prepare()
        return model

    def _params_from_parts(self, parts: list[np.ndarray], stay, gvar: np.ndarray) -> None:
        """Parameters from the frames of each state (means, covariances, k-means mixture
        components) with self-loop probabilities ``stay`` (scalar or per state)."""
        rng = np.random.default_rng(self.random_state)
        d = parts[0].shape[1]
        n, m = self.n_states, self.n_mix
        self.startprob_ = np.zeros(n)
        self.startprob_[0] = 1.0
        self.transmat_ = left_to_right_transmat(n, stay, self.skip)
        gvar = gvar + self.min_covar
        self.weights_ = np.full((n, m), 1.0 / m)
        self.means_ = np.zeros((n, m, d))
        if self.full:
            self.covars_ = np.zeros((n, 1, d, d))
        else:
            self.covars_ = np.zeros((n, m, d))
        for i, P in enumerate(parts):
            if self.full:
                self.means_[i, 0] = P.mean(axis=0)
                if len(P) > d:
                    C = np.cov(P, rowvar=False)
                else:  # too few frames for a full covariance: shrink to the global variances
                    C = np.diag(gvar)
                self.covars_[i, 0] = C + self.min_covar * np.eye(d)
            else:
                C = kmeans(P, m, rng)
                self.means_[i] = C
                lab = np.argmin(((P[:, None, :] - C[None]) ** 2).sum(-1), axis=1)
                for j in range(m):
                    Q = P[lab == j]
                    v = Q.var(axis=0) if len(Q) > 1 else gvar
                    self.covars_[i, j] = np.maximum(v, 0.0) + self.min_covar
                    self.weights_[i, j] = max(len(Q), 1)
                self.weights_[i] /= self.weights_[i].sum()

    def _hmmlearn_model(self):
        from hmmlearn import hmm

        common = dict(n_components=self.n_states, min_covar=self.min_covar, n_iter=self.n_iter,
                      tol=self.tol, random_state=self.random_state, init_params="",
                      implementation="scaling")
        if self.full:
            model = hmm.GaussianHMM(covariance_type="full", params="stmc", **common)
            model.means_ = self.means_[:, 0].copy()
            model.covars_ = self.covars_[:, 0].copy()
        else:
            # MAP covariance update (v = (min_covar + S) / (N + 1)): hmmlearn's GMMHMM does not
            # apply min_covar in its M-step, and its default prior lets variances collapse
            model = _gmmhmm_class()(n_mix=self.n_mix, covariance_type="diag", params="stmcw",
                                    covars_prior=-1.0, covars_weight=self.min_covar / 2.0,
                                    **common)
            model.means_ = self.means_.copy()
            model.covars_ = self.covars_.copy()
            model.weights_ = self.weights_.copy()
        model.startprob_ = self.startprob_.copy()
        model.transmat_ = self.transmat_.copy()
        return model

    def fit(self, sequences: list[np.ndarray] | np.ndarray) -> LeftToRightHMM:
        """Train on one ``(T, d)`` sequence or a list of them (Baum–Welch in hmmlearn)."""
        if isinstance(sequences, np.ndarray):
            sequences = [sequences]
        sequences = [np.asarray(X, dtype=np.float64) for X in sequences if len(X) > 0]
        if not sequences:
            raise ValueError("no non-empty training sequence")
        self.n_features_ = sequences[0].shape[1]
        self._init_params(sequences)
        if self.n_iter > 0:
            model = self._hmmlearn_model()
            X = np.concatenate(sequences)
            lengths = [len(s) for s in sequences]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    model.fit(X, lengths)
                except ValueError:  # scaling underflow on an odd sequence: log-space instead
                    model = self._hmmlearn_model()
                    model.implementation = "log"
                    model.fit(X, lengths)
            self.monitor_ = model.monitor_
            init_A = self.transmat_
            A = np.asarray(model.transmat_, dtype=float)
            # states EM never visited get an all-zero (or NaN) row: keep their initial row
            bad = ~np.isfinite(A).all(axis=1) | (np.abs(A.sum(axis=1) - 1.0) > 1e-6)
            A[bad] = init_A[bad]
            self.transmat_ = A / A.sum(axis=1, keepdims=True)
            if self.full:
                self.means_ = np.asarray(model.means_)[:, None, :]
                C = np.asarray(model.covars_, dtype=float)
                C = 0.5 * (C + np.swapaxes(C, 1, 2))
                w, V = np.linalg.eigh(C)  # floor the eigenvalues: hmmlearn's full M-step
                w = np.maximum(w, self.min_covar)  # does not apply min_covar
                C = np.einsum("nij,nj,nkj->nik", V, w, V)
                self.covars_ = C[:, None, :, :]
            else:
                self.means_ = np.asarray(model.means_)
                self.covars_ = np.maximum(np.asarray(model.covars_), self.min_covar)
                w = np.maximum(np.asarray(model.weights_), 1e-6)
                self.weights_ = w / w.sum(axis=1, keepdims=True)
            if not all(np.isfinite(getattr(self, k)).all() for k in self._ARRAYS):
                self._init_params(sequences)  # EM diverged: fall back to the segmental estimate
        self._prepare()
        return self

    # --- scoring ------------------------------------------------------------------------
    def _prepare(self) -> None:
        """Cache what frame scoring needs (Cholesky factors or inverse variances)."""
        with np.errstate(divide="ignore"):
            self._logA = np.log(self.transmat_)
            self._logpi = np.log(self.startprob_)
            self._logw = np.log(np.maximum(self.weights_, 1e-300))
        if self.full:
            L = np.linalg.cholesky(self.covars_[:, 0])  # (n, d, d)
            self._chol = L
            self._logdet = 2.0 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)
        else:
            self._ivar = 1.0 / self.covars_
            self._logdet = np.log(self.covars_).sum(axis=2)  # (n, m)

    def frame_loglik(self, X: np.ndarray) -> np.ndarray:
        """Emission log-densities ``(T, n_states)`` of frames ``X (T, d)``."""
        X = np.asarray(X, dtype=np.float64)
        d = X.shape[1]
        if self.full:
            out = np.empty((len(X), self.n_states))
            for i in range(self.n_states):
                diff = X - self.means_[i, 0]
                from scipy.linalg import solve_triangular

                z = solve_triangular(self._chol[i], diff.T, lower=True)
                out[:, i] = -0.5 * (d * _LOG2PI + self._logdet[i] + (z * z).sum(axis=0))
            return out
        # diagonal mixtures: (T, n, m) via expanded quadratic form
        ivar = self._ivar  # (n, m, d)
        mu = self.means_
        q = (X**2) @ ivar.reshape(-1, d).T - 2.0 * X @ (mu * ivar).reshape(-1, d).T
        q += (mu**2 * ivar).sum(-1).reshape(-1)
        comp = -0.5 * (d * _LOG2PI + self._logdet.reshape(-1) + q)
        comp = comp.reshape(len(X), self.n_states, self.n_mix) + self._logw[None]
        return log_sum_exp(comp, axis=2)

    def _forward(self, logB: np.ndarray) -> np.ndarray:
        alpha = self._logpi + logB[0]
        for t in range(1, len(logB)):
            alpha = log_sum_exp(alpha[:, None] + self._logA, axis=0) + logB[t]
        return alpha

    def score(self, X: np.ndarray) -> float:
        """log P(X) summed over all final states (hmmlearn's ``score``)."""
        return float(log_sum_exp(self._forward(self.frame_loglik(X)), axis=0))

    def score_end(self, X: np.ndarray) -> float:
        """log P(X, chain ends in the last state): the whole model was traversed."""
        return float(self._forward(self.frame_loglik(X))[-1])

    # --- generation ---------------------------------------------------------------------
    def expected_durations(self) -> np.ndarray:
        """Expected frames in each state, ``1 / (1 - a_ii)`` (6.17); ``(n,)``.

        The last state has no exit (``a_ii = 1``); it gets the mean of the other states.
        """
        a = np.clip(np.diag(self.transmat_), 0.0, 1.0 - 1e-6)
        d = 1.0 / (1.0 - a)
        if self.n_states > 1:
            d[-1] = d[:-1].mean()
        return d

    # --- (de)serialisation -------------------------------------------------------------
    _ARRAYS = ("startprob_", "transmat_", "weights_", "means_", "covars_")

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Fitted parameters plus hyper-parameters as plain arrays (no pickle needed)."""
        out = {k: np.asarray(getattr(self, k), dtype=np.float64) for k in self._ARRAYS}
        out["hyper"] = np.array([self.n_states, self.n_mix, int(self.skip), int(self.full),
                                 self.min_covar], dtype=np.float64)
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> LeftToRightHMM:
        """Inverse of :meth:`to_arrays`; raises ``ValueError`` on inconsistent shapes."""
        h = arrays["hyper"]
        n, m, skip, full, min_covar = int(h[0]), int(h[1]), bool(h[2]), bool(h[3]), float(h[4])
        model = cls(n_states=n, emission="gaussian" if full else "gmm", n_mix=m, skip=skip,
                    min_covar=min_covar)
        for k in cls._ARRAYS:
            setattr(model, k, np.asarray(arrays[k], dtype=np.float64))
        d = model.means_.shape[-1]
        want = {"startprob_": (n,), "transmat_": (n, n), "weights_": (n, m),
                "means_": (n, m, d), "covars_": (n, 1, d, d) if full else (n, m, d)}
        for k, shape in want.items():
            if getattr(model, k).shape != shape:
                raise ValueError(f"HMM array {k} has shape {getattr(model, k).shape}, "
                                 f"expected {shape}")
        if not np.allclose(model.transmat_.sum(axis=1), 1.0, atol=1e-6):
            raise ValueError("HMM transition rows do not sum to 1")
        model.n_features_ = d
        model._prepare()
        return model


def stack_models(models: list[LeftToRightHMM]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pad several HMMs to a common state count for batched decoding.

    Returns ``logA (L, P, P)``, ``logpi (L, P)`` and ``last (L,)`` (index of each model's last
    state); padded states are unreachable (``-inf``).
    """
    P = max(m.n_states for m in models)
    L = len(models)
    logA = np.full((L, P, P), -np.inf)
    logpi = np.full((L, P), -np.inf)
    last = np.zeros(L, dtype=int)
    for k, m in enumerate(models):
        n = m.n_states
        logA[k, :n, :n] = m._logA
        logpi[k, :n] = m._logpi
        last[k] = n - 1
    return logA, logpi, last


def stacked_frame_loglik(models: list[LeftToRightHMM], X: np.ndarray) -> np.ndarray:
    """Emission log-densities of every model's states: ``(T, L, P)``, padding ``-inf``."""
    P = max(m.n_states for m in models)
    out = np.full((len(X), len(models), P), -np.inf)
    for k, m in enumerate(models):
        out[:, k, : m.n_states] = m.frame_loglik(X)
    return out


def log_sum_exp(a: np.ndarray, axis: int) -> np.ndarray:
    """``scipy.special.logsumexp(a, axis=axis)`` of a real float array, bit for bit.

    The same arithmetic in the same order as scipy 1.17's real-input path without weights
    (the maximum ``a_max`` and the count ``m`` of its occurrences; the other terms
    ``exp(a - a_max)`` summed over ``axis``, divided by ``m``;
    ``log1p(s) + log(m) + a_max``), without its array-API dispatch and complex-input
    handling, and with its fallback for non-finite results (``log(sum(exp(a)))``) reduced to
    what it gives there: ``a_max`` where that is ``-inf`` or ``+inf``.  A NaN anywhere in
    ``a`` hands the whole array to scipy (the sign bit of the NaN that comes out depends on
    its order of operations).

    Parameters
    ----------
    a : ndarray, shape ``(..., n, ...)``
        Real floating-point values (``-inf``, ``+inf`` and NaN allowed).
    axis : int
        The axis summed over (length ``n >= 1``).

    Returns
    -------
    ndarray, shape of ``a`` without ``axis``
        ``log(sum(exp(a), axis))``.
    """
    a_max = a.max(axis=axis, keepdims=True)
    if np.isnan(a_max).any():  # which NaN (its sign bit) comes out depends on scipy's order
        return logsumexp(a, axis=axis)
    i_max = a == a_max
    m = i_max.sum(axis=axis, keepdims=True, dtype=a.dtype)
    with np.errstate(invalid="ignore", divide="ignore"):
        e = np.exp(a - a_max)
        np.copyto(e, 0.0, where=i_max)  # the maxima are kept out of the sum (scipy: -inf)
        s = e.sum(axis=axis, keepdims=True)
        s /= m
        out = np.log1p(s)
        out += np.log(m)
    out += a_max
    np.copyto(out, a_max, where=~np.isfinite(a_max))
    return out.squeeze(axis)


def _band(logA: np.ndarray) -> np.ndarray | None:
    """The diagonals of ``logA (L, P, P)`` as ``(D, L, P)``, entry ``[d, l, j]`` being
    ``logA[l, j - d, j]`` (``-inf`` for ``j < d``), when every finite entry lies on one of
    ``D <= 3`` diagonals ``j - i = 0 .. D - 1``; otherwise ``None``."""
    L, P, _ = logA.shape
    i, j = np.nonzero(np.isfinite(logA).any(axis=0))
    if len(i) and ((j < i).any() or (j - i).max() > 2):
        return None
    D = int((j - i).max()) + 1 if len(i) else 1
    diag = np.full((D, L, P), -np.inf)
    for d in range(D):
        diag[d, :, d:] = logA[:, np.arange(P - d), np.arange(d, P)]
    return diag


def _tame(*arrays: np.ndarray, n_steps: int) -> bool:
    """No NaN or ``+inf`` in ``arrays`` and finite values too small for ``n_steps`` sums of
    them to overflow: every forward variable is then finite or ``-inf``."""
    big = 0.0
    for x in arrays:
        if np.isnan(x).any() or np.isposinf(x).any():
            return False
        big += float(np.max(np.abs(x), where=np.isfinite(x), initial=0.0))
    return (big + 2.0) * (n_steps + 1) < 1e300


def span_logliks(logB: np.ndarray, logA: np.ndarray, logpi: np.ndarray, last: np.ndarray,
                 starts: np.ndarray, max_len: int, any_state: bool = False):
    """log P(frames ``s .. s+k``, end in the last state) for many starts and models at once.

    Parameters
    ----------
    logB : ndarray, shape ``(T, L, P)``
        Emission log-densities from :func:`stacked_frame_loglik` (padding ``-inf``).
    logA, logpi, last : ndarray, shapes ``(L, P, P)``, ``(L, P)``, ``(L,)``
        From :func:`stack_models`.
    starts : ndarray, shape ``(S,)``
        Frame indices the spans start at.
    max_len : int
        Longest span scored.
    any_state : bool
        Also return, as a second array of the same shape, the prefix likelihood log
        P(frames ``s .. s+k``) ending in *any* state (the score of a segment heard only in
        part).

    Returns
    -------
    ndarray, shape ``(S, L, max_len)``
        Entry ``[:, :, k]`` scores the ``k + 1`` frames from each start (``-inf`` where the
        span runs past ``T``); with ``any_state`` a pair of such arrays.

    Notes
    -----
    The forward recursion runs once per distinct start before ``T`` (the others score
    ``-inf``), a start dropping out at the offset its spans run past ``T``: vectorised over
    starts and models, one log-sum-exp (:func:`log_sum_exp`, scipy's arithmetic) per frame
    offset.  For left-to-right models (every state reached only from itself and at most
    its two predecessors) the log-sum-exp runs over those diagonals alone: the terms left
    out are ``exp(-inf) = 0``, and with at most two terms besides the maximum their order
    cannot change the rounded sum, so the result is the same, bit for bit, as over all
    ``P`` states (checked: :func:`_tame` inputs only, where no term is NaN).
    """
    T = logB.shape[0]
    starts = np.asarray(starts, dtype=int)
    S, L, P = len(starts), logA.shape[0], logA.shape[1]
    out = np.full((S, L, max_len), -np.inf)
    anyo = np.full((S, L, max_len), -np.inf) if any_state else None
    if S == 0 or max_len == 0:
        return (out, anyo) if any_state else out
    valid = starts < T
    u, inv = np.unique(starts[valid], return_inverse=True)  # ascending
    if len(u) == 0:
        return (out, anyo) if any_state else out
    n_steps = int(min(max_len, T - u[0]))  # offsets with a span inside the frames
    diag = _band(logA) if _tame(logB, logA, logpi, n_steps=n_steps) else None
    res = np.full((len(u), L, n_steps), -np.inf)
    resa = np.full((len(u), L, n_steps), -np.inf) if any_state else None
    lab = np.arange(L)[None, :]
    alpha = logpi[None] + logB[np.clip(u, 0, T - 1)]  # (U, L, P)
    if diag is not None:
        D = len(diag)
        pad = np.full((len(u), L, P + D - 1), -np.inf)  # alpha behind D - 1 unreachable states
    for k in range(n_steps):
        n = int(np.searchsorted(u, T - k))  # the starts whose span k + 1 is inside the frames
        if k:
            alpha = alpha[:n]
            if diag is None:
                a = alpha[:, :, :, None] + logA[None]
                alpha = log_sum_exp(a, axis=2)
            else:
                pad = pad[:n]
                pad[:, :, D - 1:] = alpha
                a = np.empty((D, n, L, P))
                for d in range(D):
                    np.add(pad[:, :, D - 1 - d: D - 1 - d + P], diag[d], out=a[d])
                alpha = log_sum_exp(a, axis=0)
            alpha += logB[np.minimum(u[:n] + k, T - 1)]
        res[:n, :, k] = alpha[np.arange(n)[:, None], lab, last[None, :]]
        if any_state:
            resa[:n, :, k] = log_sum_exp(alpha, axis=2)
    out[valid, :, :n_steps] = res[inv]
    if any_state:
        anyo[valid, :, :n_steps] = resa[inv]
    return (out, anyo) if any_state else out
