"""Unsupervised discovery of recurrent music and dance patterns and their co-occurrence
(thesis ch. 4, §2.1–2.2).

:class:`ParallelHMM` is the parallel left-to-right HMM of Fig. 2.3: ``n_branches`` branches
λ_1..λ_M, each a :class:`~livedance.learn.hmm.LeftToRightHMM` of ``n_states`` states (the one
shared builder), entered at their first state and left from their last.  Viterbi decoding of a
feature stream through it (eq. 4.2) cuts the stream into segments ε_l, each explained by one
branch m_l; the frame labels ℓ_t (eq. 4.4) are the branch of the segment holding frame t.

Training is unsupervised (the thesis used HTK, which it does not describe): the standardised
(optionally whitened-PCA) frames are cut into chunks of ``2 × n_states`` frames, the chunks are
clustered (k-means on the means of their two halves) and each cluster seeds a branch by uniform
segmentation; then segmental k-means (Viterbi training) alternates (a) a Viterbi segmentation
of every stream through the whole parallel model and (b) re-estimation of every state's
Gaussian and self-loop, the branch priors and the last states' exits from that alignment, until
the per-frame log-likelihood α stops improving.  A branch left without segments is re-seeded
with half of the largest branch's segments.

The number of branches is chosen with the thesis' two fitness measures (:func:`select_branches`,
Fig. 4.1): α = (1/T) log P(F | Λ) (eq. 4.5), which grows with M, and β, the mean log-likelihood
margin of each segment's best branch over its second best (eqs. 4.6–4.7), which shrinks as the
patterns split into similar ones; M is taken where the two curves, each normalised to [0, 1]
over the candidates, cross.

The correlation analysis (§4.2) is the co-occurrence matrix of two label streams on a common
frame grid (:func:`cooccurrence`: row percentages as in Tables 4.1–4.6), with two measures the
thesis does not give but a reader needs to judge a table: the mutual information between the
streams and its distribution when one stream is circularly shifted against the other
(:func:`shift_test`: the co-occurrence chance would give), and the agreement of a discovered
labelling with known labels (:func:`label_agreement`: NMI and purity against, e.g., the
expert's figure labels).

Streaming: :class:`OnlineSegmenter` runs the same Viterbi frame by frame and emits a segment
as soon as every surviving path agrees on it (convergence-point traceback), so block-by-block
feeding gives exactly the whole-stream segmentation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from livedance.learn.hmm import LeftToRightHMM, _kmeans, span_logliks, stack_models

_NEG = -1e300
_STAY, _NEXT, _ENTER = 0, 1, 2


@dataclass
class Segmentation:
    """Viterbi segmentation of one stream: ``labels (T,)`` branch of every frame, ``states
    (T,)`` state within the branch, ``segments (L, 3)`` int rows ``[start, end, branch]`` (end
    exclusive), ``loglik`` log P(F | Λ) of the best path (nats)."""

    labels: np.ndarray
    states: np.ndarray
    segments: np.ndarray
    loglik: float


def _viterbi_step(d: np.ndarray, lb: np.ndarray, stay: np.ndarray, nxt: np.ndarray,
                  log_exit: np.ndarray, log_prior: np.ndarray):
    """One Viterbi frame for ``P`` streams at once.

    ``d (P, M, N)`` scores after the previous frame, ``lb (P, M, N)`` this frame's emission
    log-densities; ``stay (M, N)``, ``nxt (M, N-1)``, ``log_exit (M,)``, ``log_prior (M,)``.
    Returns the new scores ``(P, M, N)``, how each state was reached ``(P, M, N)`` int8
    (stay / next / entered from a last state) and which branch that last state was in ``(P,)``.
    """
    N = d.shape[2]
    new = d + stay
    code = np.zeros(d.shape, dtype=np.int8)
    if N > 1:
        mv = d[:, :, :-1] + nxt
        better = mv > new[:, :, 1:]
        new[:, :, 1:] = np.where(better, mv, new[:, :, 1:])
        code[:, :, 1:] = better
    ex = d[:, :, N - 1] + log_exit
    frm = np.argmax(ex, axis=1)
    enter = ex[np.arange(len(d)), frm][:, None] + log_prior
    b0 = enter > new[:, :, 0]
    new[:, :, 0] = np.where(b0, enter, new[:, :, 0])
    code[:, :, 0] = np.where(b0, _ENTER, code[:, :, 0])
    return new + lb, code, frm


def _back_one(code: int, frm: int, m: int, i: int, n_states: int) -> tuple[int, int]:
    """The state one frame before state ``(m, i)``, reached by ``code`` (scalar form of
    :func:`_predecessors`)."""
    if code == _ENTER:
        return int(frm), n_states - 1
    return m, (i if code == _STAY else i - 1)


def _end_state(d: np.ndarray) -> tuple[int, int]:
    """Best final state of scores ``d (M, N)``: in a branch's last state where one is
    reachable, else anywhere."""
    N = d.shape[1]
    if d[:, N - 1].max() > _NEG / 2:
        return int(np.argmax(d[:, N - 1])), N - 1
    m, i = np.unravel_index(int(np.argmax(d)), d.shape)
    return int(m), int(i)


def _predecessors(code: np.ndarray, frm, bm: np.ndarray, bi: np.ndarray, n_states: int):
    """States one frame earlier of states ``(bm, bi)`` reached by ``code`` (their codes)."""
    pm = np.where(code == _ENTER, frm, bm)
    pi = np.where(code == _STAY, bi, np.where(code == _NEXT, bi - 1, n_states - 1))
    return pm, pi


class ParallelHMM:
    """Parallel left-to-right HMM for unsupervised temporal segmentation (Fig. 2.3, §4.1).

    Parameters
    ----------
    n_branches: M, the number of recurrent patterns.
    n_states: N, states per branch, each one diagonal Gaussian (a pattern lasts at least N
        frames).
    n_components: principal components the standardised frames are projected on (whitened)
        before modelling; ``None`` keeps all features.
    min_covar: variance floor (standardised units).
    n_iter: segmental re-estimation rounds at most; ``tol``: stop when α gains less than this
        (nats per frame).

    Fitted: ``mean_ (d,)``, ``scale_ (d,)``, ``components_ (k, d)`` (projection),
    ``branches_`` (M :class:`~livedance.learn.hmm.LeftToRightHMM`), ``log_prior_ (M,)``
    (branch entry), ``log_stay_last_ (M,)`` and ``log_exit_ (M,)`` (the last state),
    ``history_`` (α after every round).
    """

    def __init__(self, n_branches: int = 5, n_states: int = 8, n_components: int | None = None,
                 min_covar: float = 1e-2, n_iter: int = 10, tol: float = 1e-3,
                 random_state: int = 0):
        if n_branches < 1 or n_states < 1:
            raise ValueError("n_branches and n_states must be >= 1")
        self.n_branches = int(n_branches)
        self.n_states = int(n_states)
        self.n_components = n_components
        self.min_covar = float(min_covar)
        self.n_iter = int(n_iter)
        self.tol = float(tol)
        self.random_state = random_state

    # --- features -----------------------------------------------------------------------
    def _fit_projection(self, sequences: list[np.ndarray]) -> None:
        allX = np.concatenate(sequences)
        self.mean_ = allX.mean(axis=0)
        sd = allX.std(axis=0)
        self.scale_ = np.where(sd > 1e-8, sd, 1.0)
        d = allX.shape[1]
        k = d if self.n_components is None else int(min(self.n_components, d))
        if k >= d:
            self.components_ = np.eye(d)
            return
        Z = (allX - self.mean_) / self.scale_
        w, V = np.linalg.eigh(Z.T @ Z / len(Z))  # ascending eigenvalues
        top = np.argsort(w)[::-1][:k]
        self.components_ = V[:, top].T / np.sqrt(np.maximum(w[top], 1e-12))[:, None]

    def transform(self, X: np.ndarray) -> np.ndarray:
        """Frames ``(T, d)`` → the modelled space ``(T, k)``."""
        return ((np.asarray(X, float) - self.mean_) / self.scale_) @ self.components_.T

    # --- training -----------------------------------------------------------------------
    def _hyper(self) -> dict:
        return dict(emission="gmm", n_mix=1, skip=False, min_covar=self.min_covar, n_iter=0,
                    random_state=self.random_state)

    def _initial_groups(self, Zs: list[np.ndarray], rng) -> list[list[np.ndarray]]:
        c = 2 * self.n_states
        chunks, desc = [], []
        for Z in Zs:
            for a in range(0, len(Z) - c + 1, c):
                ch = Z[a:a + c]
                chunks.append(ch)
                desc.append(np.concatenate([ch[: c // 2].mean(0), ch[c // 2:].mean(0)]))
        if len(chunks) < self.n_branches:
            raise ValueError(f"{sum(len(z) for z in Zs)} frames are too few for "
                             f"{self.n_branches} patterns of {self.n_states} states")
        D = np.asarray(desc)
        C = _kmeans(D, self.n_branches, rng, n_iter=20)
        lab = np.argmin(((D[:, None, :] - C[None]) ** 2).sum(-1), axis=1)
        return [[chunks[i] for i in np.flatnonzero(lab == m)] for m in range(self.n_branches)]

    def fit(self, sequences: list[np.ndarray] | np.ndarray) -> ParallelHMM:
        """Train on one ``(T, d)`` stream or a list of them (unsupervised)."""
        if isinstance(sequences, np.ndarray):
            sequences = [sequences]
        sequences = [np.asarray(X, float) for X in sequences if len(X) >= self.n_states]
        if not sequences:
            raise ValueError(f"no stream of at least {self.n_states} frames")
        rng = np.random.default_rng(self.random_state)
        self._fit_projection(sequences)
        Zs = [self.transform(X) for X in sequences]
        M, N = self.n_branches, self.n_states
        T = sum(len(Z) for Z in Zs)
        # seed: uniform segmentation of the clustered chunks
        self.branches_ = [LeftToRightHMM(N, **self._hyper()).fit(g)
                          for g in self._reseed(self._initial_groups(Zs, rng))]
        self.log_prior_ = np.full(M, -np.log(M))
        self._set_last(np.array([b.transmat_[max(N - 2, 0), max(N - 2, 0)] if N > 1 else 0.5
                                 for b in self.branches_]))
        self.history_: list[float] = []
        best = None
        for _ in range(max(1, self.n_iter)):
            segs = self.segment_many(Zs, transformed=True)
            alpha = sum(s.loglik for s in segs) / T
            self.history_.append(alpha)
            if best is not None and alpha <= best[0] + self.tol:
                if alpha < best[0]:  # a worse round (a re-seed): keep the better model
                    self._restore(best[1])
                break
            best = (alpha, self._snapshot())
            self._reestimate(Zs, segs)
        return self

    def _reestimate(self, Zs: list[np.ndarray], segs: list[Segmentation]) -> None:
        """Segmental k-means M-step: every branch from the frames aligned to its states."""
        M, N = self.n_branches, self.n_states
        Z = np.concatenate(Zs)
        lab = np.concatenate([s.labels for s in segs])
        st = np.concatenate([s.states for s in segs])
        counts = np.zeros(M)
        for s in segs:
            np.add.at(counts, s.segments[:, 2], 1)
        branches = []
        for m in range(M):
            if counts[m] == 0:  # unused: re-seed from the largest branch's segments below
                branches.append(None)
                continue
            on = lab == m
            parts = [Z[on & (st == i)] for i in range(N)]
            b = LeftToRightHMM.from_alignment(parts, int(counts[m]), **self._hyper())
            branches.append(b)
        if any(b is None for b in branches):
            groups: list[list[np.ndarray]] = [[] for _ in range(M)]
            for Zp, s in zip(Zs, segs, strict=True):
                for a, e, m in s.segments:
                    groups[m].append(Zp[a:e])
            new = self._reseed(groups)
            for m in range(M):
                if branches[m] is None or len(new[m]) != len(groups[m]):
                    branches[m] = LeftToRightHMM(N, **self._hyper()).fit(new[m])
        last = np.zeros(M)
        np.add.at(last, lab[st == N - 1], 1)
        self.branches_ = branches
        self.log_prior_ = np.log((counts + 1.0) / (counts.sum() + M))
        self._set_last(np.clip(1.0 - (counts + 1.0) / (last + 2.0), 0.01, 0.99))

    def _snapshot(self):
        return (list(self.branches_), self.log_prior_.copy(), self.log_stay_last_.copy())

    def _restore(self, snap) -> None:
        self.branches_, self.log_prior_, stay = snap
        self._set_last(np.exp(stay))

    def _set_last(self, stay) -> None:
        stay = np.asarray(stay, float)
        self.log_stay_last_ = np.log(stay)
        self.log_exit_ = np.log1p(-stay)

    @staticmethod
    def _reseed(groups: list[list[np.ndarray]]) -> list[list[np.ndarray]]:
        """Give every empty branch half of the largest branch's segments."""
        groups = [list(g) for g in groups]
        for m in range(len(groups)):
            if groups[m]:
                continue
            big = int(np.argmax([sum(len(s) for s in g) for g in groups]))
            g = groups[big]
            if len(g) >= 2:
                order = np.argsort([len(s) for s in g])
                groups[m] = [g[i] for i in order[::2]]
                groups[big] = [g[i] for i in order[1::2]]
            else:  # one long segment: split it in two
                h = len(g[0]) // 2
                groups[big], groups[m] = [g[0][:h]], [g[0][h:]]
        return groups

    # --- decoding -----------------------------------------------------------------------
    def frame_loglik(self, Z: np.ndarray) -> np.ndarray:
        """Emission log-densities ``(T, M, N)`` of projected frames ``Z (T, k)``."""
        return np.stack([b.frame_loglik(Z) for b in self.branches_], axis=1)

    def tables(self) -> tuple[np.ndarray, np.ndarray]:
        """Log stay ``(M, N)`` and log next ``(M, N-1)`` transition probabilities."""
        M, N = self.n_branches, self.n_states
        stay = np.empty((M, N))
        nxt = np.empty((M, max(N - 1, 0)))
        with np.errstate(divide="ignore"):
            for m, b in enumerate(self.branches_):
                A = b.transmat_
                stay[m, :N - 1] = np.log(np.diag(A)[:N - 1])
                nxt[m] = np.log(A[np.arange(N - 1), np.arange(1, N)])
        stay[:, N - 1] = self.log_stay_last_
        return np.maximum(stay, _NEG), np.maximum(nxt, _NEG)

    def segment_many(self, streams: list[np.ndarray], transformed: bool = False
                     ) -> list[Segmentation]:
        """Viterbi segmentation (eqs. 4.2–4.4) of several streams ``(T_p, d)`` at once."""
        Zs = [np.asarray(X, float) if transformed else self.transform(X) for X in streams]
        M, N = self.n_branches, self.n_states
        P = len(Zs)
        lens = np.array([len(Z) for Z in Zs])
        if P == 0:
            return []
        Tm = int(lens.max())
        lb = np.zeros((Tm, P, M, N))
        for p, Z in enumerate(Zs):
            if len(Z):
                lb[: len(Z), p] = self.frame_loglik(Z)
        stay, nxt = self.tables()
        codes = np.empty((Tm, P, M, N), dtype=np.int8)
        froms = np.zeros((Tm, P), dtype=np.int64)
        final = np.full((P, M, N), _NEG)
        d = np.full((P, M, N), _NEG)
        d[:, :, 0] = self.log_prior_
        d += lb[0]
        codes[0] = _ENTER
        off = np.zeros(P)
        for t in range(1, Tm):
            done = lens == t  # streams whose last frame was t - 1
            if done.any():
                final[done] = d[done]
            top = d.max(axis=(1, 2))  # rescale; the offset goes to ``off``
            d = np.maximum(d - top[:, None, None], _NEG)
            off += np.where(t < lens, top, 0.0)
            d, codes[t], froms[t] = _viterbi_step(d, lb[t], stay, nxt, self.log_exit_,
                                                  self.log_prior_)
        done = lens == Tm
        final[done] = d[done]
        out = []
        for p in range(P):
            out.append(self._backtrack(final[p], codes[: lens[p], p], froms[: lens[p], p],
                                       float(off[p])))
        return out

    def _backtrack(self, d: np.ndarray, codes: np.ndarray, froms: np.ndarray,
                   offset: float) -> Segmentation:
        N = self.n_states
        T = len(codes)
        if T == 0:
            return Segmentation(np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3), int), 0.0)
        m, i = _end_state(d)
        score = float(d[m, i]) + offset
        labels = np.empty(T, dtype=int)
        states = np.empty(T, dtype=int)
        entered = np.zeros(T, dtype=bool)
        for t in range(T - 1, -1, -1):
            labels[t], states[t] = m, i
            c = int(codes[t, m, i])
            entered[t] = c == _ENTER
            if t:
                m, i = _back_one(c, froms[t], m, i, N)
        return Segmentation(labels, states, _segments(labels, entered), score)

    def segment(self, X: np.ndarray, transformed: bool = False) -> Segmentation:
        """Viterbi segmentation of one stream ``(T, d)``."""
        return self.segment_many([X], transformed)[0]

    def score(self, X: np.ndarray) -> float:
        """α of a stream: (1/T) log P(F | Λ) of the best path (eq. 4.5), nats per frame."""
        return self.segment(X).loglik / max(len(X), 1)

    def segment_logliks(self, Z: np.ndarray, segments: np.ndarray) -> np.ndarray:
        """log P(ε_l | λ_m) (each branch traversed to its last state), ``(L, M)``, for
        segments ``[start, end, ·]`` of projected frames ``Z``."""
        logA, logpi, last = stack_models(self.branches_)
        logB = self.frame_loglik(Z)
        lens = segments[:, 1] - segments[:, 0]
        out = np.empty((len(segments), self.n_branches))
        for n in np.unique(lens):  # one batched forward pass per segment length
            idx = np.flatnonzero(lens == n)
            out[idx] = span_logliks(logB, logA, logpi, last, segments[idx, 0], int(n))[:, :, -1]
        return out

    def separation(self, X: np.ndarray, seg: Segmentation | None = None,
                   transformed: bool = False) -> float:
        """β of a stream (eq. 4.6): (1/T) Σ_l log P(ε_l|λ_{m_l}) / P(ε_l|λ_{m*_l}), with m* the
        second-best branch for ε_l (eq. 4.7); nats per frame."""
        Z = np.asarray(X, float) if transformed else self.transform(X)
        seg = seg if seg is not None else self.segment(Z, transformed=True)
        if self.n_branches < 2 or len(seg.segments) == 0:
            return 0.0
        ll = self.segment_logliks(Z, seg.segments)
        rows = np.arange(len(ll))
        own = ll[rows, seg.segments[:, 2]]
        ll[rows, seg.segments[:, 2]] = -np.inf
        second = ll.max(axis=1)
        margin = np.where(np.isfinite(second), own - second, 0.0)
        return float(margin.sum() / len(Z))

    def segmenter(self) -> OnlineSegmenter:
        """A streaming segmenter on this model."""
        return OnlineSegmenter(self)


def _segments(labels: np.ndarray, entered: np.ndarray) -> np.ndarray:
    """``[start, end, branch]`` rows from frame labels and segment-entry flags."""
    if len(labels) == 0:
        return np.zeros((0, 3), dtype=int)
    starts = np.flatnonzero(entered)
    if len(starts) == 0 or starts[0] != 0:
        starts = np.concatenate([[0], starts])
    ends = np.concatenate([starts[1:], [len(labels)]])
    return np.stack([starts, ends, labels[starts]], axis=1).astype(int).reshape(-1, 3)


class OnlineSegmenter:
    """Streaming Viterbi through a :class:`ParallelHMM` (madmom's habit: :meth:`process` for a
    whole stream, :meth:`process_online` for a block, :meth:`reset`).

    :meth:`process_online` returns the segments ``(k, 3)`` ``[start, end, branch]`` that every
    surviving path now agrees on (convergence-point traceback); :meth:`finish` ends the stream
    and returns the whole :class:`Segmentation`, identical to
    :meth:`ParallelHMM.segment` on the whole stream.  The work per block grows only with the
    frames not yet agreed on (the agreed labels are kept, one int per frame, for ``finish``).
    """

    def __init__(self, model: ParallelHMM):
        self.model = model
        self._stay, self._next = model.tables()
        self.reset()

    def reset(self) -> None:
        """Start a new stream."""
        self.t = 0
        self._d: np.ndarray | None = None
        self._off = 0.0
        self._codes: list[np.ndarray] = []   # pending frames: (M, N) codes
        self._froms: list[int] = []
        self._labels: list[int] = []         # committed frames
        self._states: list[int] = []
        self._entered: list[bool] = []
        self._open: tuple[int, int] | None = None  # (start, branch) of the last agreed segment
        self._closed: list[tuple[int, int, int]] = []  # agreed, not yet returned

    def _feed(self, lb: np.ndarray) -> None:
        m = self.model
        for row in lb:
            if self._d is None:
                d = np.full((1, m.n_branches, m.n_states), _NEG)
                d[0, :, 0] = m.log_prior_
                self._d = d + row[None]
                self._codes.append(np.full(row.shape, _ENTER, dtype=np.int8))
                self._froms.append(0)
                continue
            top = self._d.max()
            self._d = np.maximum(self._d - top, _NEG)
            self._off += top
            self._d, code, frm = _viterbi_step(self._d, row[None], self._stay, self._next,
                                               m.log_exit_, m.log_prior_)
            self._codes.append(code[0])
            self._froms.append(int(frm[0]))

    def process_online(self, X: np.ndarray) -> np.ndarray:
        """Feed frames ``(n, d)``; return the newly agreed segments ``(k, 3)`` (frame indices
        from the start of the stream)."""
        X = np.asarray(X, float)
        if len(X):
            self._feed(self.model.frame_loglik(self.model.transform(X)))
            self.t += len(X)
            self._commit()
        return self._agreed()

    def process(self, X: np.ndarray) -> Segmentation:
        """Whole stream: reset, feed, finish."""
        self.reset()
        self.process_online(X)
        return self.finish()

    def _commit(self) -> None:
        n = len(self._codes)
        if n < 2:
            return
        N = self.model.n_states
        bm, bi = np.nonzero(self._d[0] > _NEG / 2)
        k = n - 1
        while k > 0:
            c = self._codes[k][bm, bi]
            bm, bi = _predecessors(c, self._froms[k], bm, bi, N)
            k -= 1
            if np.all(bm == bm[0]) and np.all(bi == bi[0]):
                self._fix(k, int(bm[0]), int(bi[0]))
                return

    def _fix(self, k: int, m: int, i: int) -> None:
        """Commit pending frames ``0..k``, frame ``k`` being in state ``(m, i)``."""
        N = self.model.n_states
        lab, st, ent = [], [], []
        for t in range(k, -1, -1):
            c = int(self._codes[t][m, i])
            lab.append(m)
            st.append(i)
            ent.append(c == _ENTER)
            m, i = _back_one(c, self._froms[t], m, i, N)
        base = len(self._labels)
        lab, st, ent = lab[::-1], st[::-1], ent[::-1]
        for j in np.flatnonzero(ent).tolist() + ([] if base or ent[0] else [0]):
            if self._open is not None and self._open[0] < base + j:
                self._closed.append((self._open[0], base + j, self._open[1]))
            if self._open is None or self._open[0] < base + j:
                self._open = (base + j, lab[j])
        self._labels.extend(lab)
        self._states.extend(st)
        self._entered.extend(ent)
        del self._codes[: k + 1]
        del self._froms[: k + 1]

    def _agreed(self) -> np.ndarray:
        out = np.array(self._closed, dtype=int).reshape(-1, 3)
        self._closed = []
        return out

    def finish(self) -> Segmentation:
        """End the stream: commit the best path (into a branch's last state where possible)."""
        score = 0.0
        if self._d is not None:  # the last frame is always pending: commit the best path
            m, i = _end_state(self._d[0])
            score = float(self._d[0, m, i]) + self._off
            self._fix(len(self._codes) - 1, m, i)
        labels = np.asarray(self._labels, dtype=int)
        seg = Segmentation(labels, np.asarray(self._states, dtype=int),
                           _segments(labels, np.asarray(self._entered, dtype=bool)), score)
        self._closed, self._open = [], None
        return seg


# --------------------------------------------------------------------------------------------
# choosing M (Fig. 4.1)
# --------------------------------------------------------------------------------------------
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


def _normalise(v: np.ndarray) -> np.ndarray:
    span = v.max() - v.min()
    return (v - v.min()) / span if span > 0 else np.zeros_like(v)


def crossing(alpha: np.ndarray, beta: np.ndarray) -> int:
    """Index where the min–max normalised α and β curves meet (α rising, β falling): the
    first candidate at which normalised α reaches normalised β, or the nearer of the two
    candidates around the crossing."""
    a, b = _normalise(np.asarray(alpha, float)), _normalise(np.asarray(beta, float))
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


# --------------------------------------------------------------------------------------------
# correlation analysis (§4.2)
# --------------------------------------------------------------------------------------------
def cooccurrence(a, b, n_a: int | None = None, n_b: int | None = None) -> np.ndarray:
    """Frame counts ``(n_a, n_b)`` of label ``i`` in stream ``a`` together with ``j`` in ``b``
    (label arrays of equal length, or lists of them, one per piece)."""
    a = np.concatenate([np.asarray(x, int) for x in a]) if isinstance(a, list) else np.asarray(a)
    b = np.concatenate([np.asarray(x, int) for x in b]) if isinstance(b, list) else np.asarray(b)
    if a.shape != b.shape:
        raise ValueError(f"label streams differ in length: {a.shape} vs {b.shape}")
    n_a = int(a.max()) + 1 if n_a is None else n_a
    n_b = int(b.max()) + 1 if n_b is None else n_b
    C = np.zeros((n_a, n_b), dtype=np.int64)
    np.add.at(C, (a, b), 1)
    return C


def row_percentages(C: np.ndarray) -> np.ndarray:
    """Each row of a co-occurrence matrix as percentages (Tables 4.1–4.6)."""
    C = np.asarray(C, float)
    s = C.sum(axis=1, keepdims=True)
    return 100.0 * np.divide(C, s, out=np.zeros_like(C), where=s > 0)


def mutual_information(C: np.ndarray) -> float:
    """Mutual information (bits) of the joint distribution given by counts ``C``."""
    C = np.asarray(C, float)
    n = C.sum()
    if n <= 0:
        return 0.0
    P = C / n
    pa, pb = P.sum(axis=1, keepdims=True), P.sum(axis=0, keepdims=True)
    nz = P > 0
    return float((P[nz] * np.log2(P[nz] / (pa @ pb)[nz])).sum())


def _agreement(fi: np.ndarray, ki: np.ndarray) -> tuple[float, float]:
    from sklearn.metrics import normalized_mutual_info_score

    C = cooccurrence(fi, ki)
    return (float(normalized_mutual_info_score(ki, fi)),
            float(C.max(axis=1).sum() / max(C.sum(), 1)))


def label_agreement(found: list[np.ndarray], known: list[np.ndarray],
                    segments: list[np.ndarray] | None = None, n_chance: int = 20,
                    seed: int = 0) -> dict:
    """How well discovered frame labels ``found`` match known labels ``known`` (one array per
    piece each): normalised mutual information (0–1) and purity (share of frames whose
    discovered label's most common known label is theirs).

    With the discovered ``segments`` (``[start, end, label]`` rows per piece), also the chance
    level: the same segments with their labels permuted at random (same durations, same label
    counts), mean of ``n_chance`` draws (``nmi_chance``, ``purity_chance``)."""
    f = np.concatenate([np.asarray(x) for x in found])
    _, ki = np.unique(np.concatenate([np.asarray(x) for x in known]), return_inverse=True)
    _, fi = np.unique(f, return_inverse=True)
    nmi, purity = _agreement(fi, ki)
    out = {"nmi": nmi, "purity": purity, "n_found": int(fi.max()) + 1,
           "n_known": int(ki.max()) + 1}
    if segments is not None:
        rng = np.random.default_rng(seed)
        allseg = [np.asarray(s, int) for s in segments]
        labs = np.concatenate([s[:, 2] for s in allseg])
        draws = []
        for _ in range(n_chance):
            perm = rng.permutation(labs)
            parts, k = [], 0
            for s in allseg:
                parts.append(np.repeat(perm[k:k + len(s)], s[:, 1] - s[:, 0]))
                k += len(s)
            draws.append(_agreement(np.concatenate(parts), ki))
        d = np.array(draws)
        out["nmi_chance"], out["purity_chance"] = float(d[:, 0].mean()), float(d[:, 1].mean())
    return out


def shift_test(a: list[np.ndarray], b: list[np.ndarray], n_shifts: int = 200,
               min_shift: int = 50, seed: int = 0) -> dict:
    """Is the co-occurrence of label streams ``a`` and ``b`` (per piece, equal lengths) more
    than chance?  The mutual information of the aligned streams against its distribution when
    every piece's ``b`` is circularly shifted by a random lag of at least ``min_shift`` frames
    (keeps each stream's own statistics and durations, breaks their alignment).

    Returns ``{"mi", "null_mean", "null_std", "z", "p"}`` (MI in bits; ``p`` the share of
    shifted MIs at or above the aligned one, with the usual +1 correction)."""
    rng = np.random.default_rng(seed)
    a = [np.asarray(x, int) for x in a]
    b = [np.asarray(x, int) for x in b]
    n_a = max(int(x.max()) for x in a if len(x)) + 1
    n_b = max(int(x.max()) for x in b if len(x)) + 1
    mi = mutual_information(cooccurrence(a, b, n_a, n_b))
    null = np.empty(n_shifts)
    for k in range(n_shifts):
        sb = []
        for x in b:
            n = len(x)
            lo = min(min_shift, max(n // 4, 1))
            lag = int(rng.integers(lo, max(n - lo, lo + 1))) if n > 1 else 0
            sb.append(np.roll(x, lag))
        null[k] = mutual_information(cooccurrence(a, sb, n_a, n_b))
    sd = float(null.std())
    return {"mi": mi, "null_mean": float(null.mean()), "null_std": sd,
            "z": float((mi - null.mean()) / sd) if sd > 0 else float("inf"),
            "p": float((1 + np.sum(null >= mi)) / (n_shifts + 1))}


# --------------------------------------------------------------------------------------------
# the streams of a danced piece (§4.3)
# --------------------------------------------------------------------------------------------
#: Joints of the body-part streams (the thesis' second case: arms and legs separately).
BODY_PARTS = {
    "left_arm": ("LeftArm", "LeftForeArm", "LeftHand", "LeftHandEnd"),
    "right_arm": ("RightArm", "RightForeArm", "RightHand", "RightHandEnd"),
    "left_leg": ("LeftLeg", "LeftFoot", "LeftToe"),
    "right_leg": ("RightLeg", "RightFoot", "RightToe"),
}


@dataclass
class PieceStreams:
    """A danced piece on one frame grid: ``times (T,)`` s, ``music (T, 39)`` MFCC means per
    frame, ``motion (T, 9J)`` joint displacements ``[f, Δf, Δ²f]`` (§3.2.1) of the whole body,
    ``parts`` the same for each :data:`BODY_PARTS` entry, ``figures (T,)`` the expert's figure
    label of every frame (``HOLD`` included)."""

    id: str
    style: str
    fps: float
    times: np.ndarray
    music: np.ndarray
    motion: np.ndarray
    parts: dict
    figures: np.ndarray


def _take_positions(corpus, take, cache: dict) -> np.ndarray:
    """Joint world positions ``(n, J, 3)`` of a capture take on the canonical skeleton."""
    if take.take not in cache:
        sk = corpus.skeleton
        a = take.angles
        src = corpus.subjects.get(take.subject) if take.subject is not None else None
        if src is not None:
            a = sk.retarget(a, src)
        cache[take.take] = sk.fk(a)
    return cache[take.take]


def piece_streams(corpus, perf, mfcc: np.ndarray, mfcc_fps: float, fps: float = 25.0,
                  cache: dict | None = None) -> PieceStreams | None:
    """The expert's choreography of ``perf`` danced with its own capture takes (each take
    time-warped onto the piece's beats), and the piece's MFCC frames ``(n, 39)`` at
    ``mfcc_fps``, on a common grid of ``fps`` frames per second over the danced span.

    A figure that names no take is danced with its label's first take; one without any
    capture (``HOLD``) holds the pose it starts from.  Returns ``None``
    when a figure's take is not in ``corpus`` (e.g. the waltz, which has no capture).
    """
    from livedance.data.corpus import beat_time
    from livedance.motion.features import displacement_features

    cache = {} if cache is None else cache
    figs = perf.figures
    if not figs:
        return None
    takes = []
    for f in figs:
        if f.take is None:  # HOLD, or a corpus that does not name takes: the label's first
            first = corpus.takes.get(f.label) or [None]
            takes.append(first[0])
            continue
        try:
            takes.append(corpus.find_take(f.take))
        except KeyError:
            return None
    t0 = beat_time(perf.beats, figs[0].start_beat)
    t1 = beat_time(perf.beats, figs[-1].end_beat)
    times = t0 + np.arange(int(np.floor((t1 - t0) * fps))) / fps
    if len(times) < 2:
        return None
    # fractional beat index of every frame (beats extrapolated at the edge periods)
    nb = max(figs[-1].end_beat + 1, len(perf.beats))
    grid = np.array([beat_time(perf.beats, i) for i in range(nb)])
    b = np.interp(times, grid, np.arange(nb, dtype=float))
    starts = np.array([f.start_beat for f in figs])
    k = np.clip(np.searchsorted(starts, b, side="right") - 1, 0, len(figs) - 1)
    J = len(corpus.skeleton.names)
    pos = np.full((len(times), J, 3), np.nan)
    for i, (f, tk) in enumerate(zip(figs, takes, strict=True)):
        on = np.flatnonzero(k == i)
        if tk is None or len(on) == 0:
            continue
        P = _take_positions(corpus, tk, cache)
        u = np.clip((b[on] - f.start_beat) / f.n_beats, 0.0, 1.0) * (len(P) - 1)
        lo = np.floor(u).astype(int)
        hi = np.minimum(lo + 1, len(P) - 1)
        w = (u - lo)[:, None, None]
        pos[on] = (1 - w) * P[lo] + w * P[hi]
    have = np.flatnonzero(~np.isnan(pos[:, 0, 0]))
    if len(have) == 0:
        return None
    # HOLD: the last pose before (or the first after, at the start)
    fill = have[np.clip(np.searchsorted(have, np.arange(len(times)), side="right") - 1,
                        0, len(have) - 1)]
    fill = np.where(np.arange(len(times)) < have[0], have[0], fill)
    pos = pos[fill]
    names = list(corpus.skeleton.names)
    motion = displacement_features(pos, names)
    parts = {}
    for name, joints in BODY_PARTS.items():
        idx = [names.index(j) for j in joints if j in names]
        cols = np.concatenate([np.arange(3 * i, 3 * i + 3) + o for o in (0, 3 * J, 6 * J)
                               for i in idx])
        parts[name] = motion[:, np.sort(cols)]
    # MFCC means over every output frame's span
    n = len(mfcc)
    e0 = np.clip(np.round(times * mfcc_fps).astype(int), 0, n - 1)
    e1 = np.clip(np.round((times + 1.0 / fps) * mfcc_fps).astype(int), e0 + 1, n)
    cs = np.concatenate([np.zeros((1, mfcc.shape[1])), np.cumsum(mfcc, axis=0)])
    music = (cs[e1] - cs[e0]) / (e1 - e0)[:, None]
    labels = np.array([figs[i].label for i in k])
    return PieceStreams(perf.id, perf.style, fps, times, music, motion, parts, labels)


# --------------------------------------------------------------------------------------------
# the whole analysis of a corpus
# --------------------------------------------------------------------------------------------
#: What each stream models: (description, states per branch N, principal components).
STREAMS = {
    "motion": ("whole-body joint displacements", 8, 12),
    "music": ("MFCC", 5, None),
    "left_arm": ("left arm joint displacements", 8, 6),
    "right_arm": ("right arm joint displacements", 8, 6),
    "left_leg": ("left leg joint displacements", 8, 6),
    "right_leg": ("right leg joint displacements", 8, 6),
}

#: Stream pairs whose co-occurrence is tabulated (thesis Tables 4.1–4.6).
PAIRS = (("music", "motion"), ("right_arm", "left_arm"), ("right_leg", "left_leg"),
         ("left_arm", "left_leg"), ("right_arm", "right_leg"), ("right_arm", "music"))


def _stream(p: PieceStreams, name: str) -> np.ndarray:
    return p.music if name == "music" else p.motion if name == "motion" else p.parts[name]


def analyse(pieces: list[PieceStreams], streams=("motion", "music"), candidates=range(2, 9),
            n_shifts: int = 200, seed: int = 0, progress=None) -> dict:
    """Thesis ch. 4 on the pieces of one style: for every stream a :class:`ParallelHMM`
    with M chosen by :func:`select_branches`, its segmentation of every piece, the agreement
    of its patterns with the expert's figures (against chance), and the co-occurrence of every
    pair of :data:`PAIRS` among ``streams`` with its shift test.  ``progress(stream, M)``.
    Returns a JSON-ready dict (models under ``"_models"``)."""
    fps = pieces[0].fps
    res: dict = {"pieces": [p.id for p in pieces], "fps": fps,
                 "frames": int(sum(len(p.times) for p in pieces)), "streams": {}, "pairs": [],
                 "_models": {}}
    labels = {}
    for name in streams:
        desc, N, k = STREAMS[name]
        X = [_stream(p, name) for p in pieces]
        sel = select_branches(X, candidates, n_states=N, n_components=k, random_state=seed,
                              progress=(lambda M, n=name: progress(n, M)) if progress else None)
        h = sel.model
        segs = h.segment_many(X)
        labels[name] = [s.labels for s in segs]
        agree = label_agreement(labels[name], [p.figures for p in pieces],
                                [s.segments for s in segs], seed=seed)
        lens = np.concatenate([s.segments[:, 1] - s.segments[:, 0] for s in segs]) / fps
        res["streams"][name] = {
            "what": desc, "n_states": N, "n_components": k, "n_features": int(X[0].shape[1]),
            "candidates": sel.candidates.tolist(), "alpha": sel.alpha.round(4).tolist(),
            "beta": sel.beta.round(4).tolist(), "branches": sel.best,
            "segments": int(len(lens)), "mean_segment_s": round(float(lens.mean()), 3),
            "figures": {k2: (round(v, 4) if isinstance(v, float) else v)
                        for k2, v in agree.items()},
            "per_piece": {p.id: [[round(float(p.times[0] + a / fps), 2),
                                  round(float(p.times[0] + b / fps), 2), int(m)]
                                 for a, b, m in s.segments] for p, s in zip(pieces, segs,
                                                                            strict=True)},
        }
        res["_models"][name] = h
    for a, b in PAIRS:
        if a not in labels or b not in labels:
            continue
        na, nb = res["streams"][a]["branches"], res["streams"][b]["branches"]
        C = cooccurrence(labels[a], labels[b], na, nb)
        test = shift_test(labels[a], labels[b], n_shifts=n_shifts, min_shift=int(2 * fps),
                          seed=seed)
        res["pairs"].append({"rows": a, "cols": b, "counts": C.tolist(),
                             "row_percent": row_percentages(C).round(2).tolist(),
                             **{k: round(v, 5) for k, v in test.items()}})
    return res


def pattern_names(stream: str, m: int) -> list[str]:
    """Table labels of a stream's patterns, as in the thesis: A_a… (music), V_a… (motion),
    LArm_a… for body parts."""
    pre = {"music": "A", "motion": "V", "left_arm": "LArm", "right_arm": "RArm",
           "left_leg": "LLeg", "right_leg": "RLeg"}.get(stream, stream)
    return [f"{pre}_{chr(ord('a') + i)}" for i in range(m)]


def format_report(results: dict) -> str:
    """Plain-text tables of :func:`analyse` results per style (``{style: result}``)."""
    from livedance.data.corpus import STYLES

    lines = []
    for st, r in results.items():
        lines.append(f"== {STYLES.get(st, st)} ({st}): {len(r['pieces'])} pieces, "
                     f"{r['frames']} frames ({r['frames'] / r['fps'] / 60:.1f} min) at "
                     f"{r['fps']:g} fps ==")
        for name, s in r["streams"].items():
            pcs = f", {s['n_components']} principal components" if s["n_components"] else ""
            lines.append(f"{name}: {s['what']} ({s['n_features']} values{pcs}), N = "
                         f"{s['n_states']} states per branch")
            lines.append("  M      " + "".join(f"{m:>8d}" for m in s["candidates"]))
            lines.append("  alpha  " + "".join(f"{v:8.2f}" for v in s["alpha"]))
            lines.append("  beta   " + "".join(f"{v:8.2f}" for v in s["beta"]))
            f = s["figures"]
            how = "normalised alpha/beta crossing" if len(s["candidates"]) > 1 else "given"
            lines.append(f"  M = {s['branches']} ({how}): "
                         f"{s['segments']} segments, mean {s['mean_segment_s']:.2f} s; vs the "
                         f"expert's {f['n_known']} figure labels: NMI {f['nmi']:.3f} (chance "
                         f"{f.get('nmi_chance', float('nan')):.3f}), purity {f['purity']:.3f} "
                         f"(chance {f.get('purity_chance', float('nan')):.3f})")
        for pr in r["pairs"]:
            rows = pattern_names(pr["rows"], len(pr["counts"]))
            cols = pattern_names(pr["cols"], len(pr["counts"][0]))
            lines.append(f"co-occurrence {pr['rows']} x {pr['cols']} (% of each row's "
                         f"frames):")
            lines.append("  " + " " * 8 + "".join(f"{c:>8s}" for c in cols))
            for name, row in zip(rows, pr["row_percent"], strict=True):
                lines.append(f"  {name:<8s}" + "".join(f"{v:8.1f}" for v in row))
            lines.append(f"  mutual information {pr['mi']:.4f} bits; circularly shifted "
                         f"{pr['null_mean']:.4f} +- {pr['null_std']:.4f} (z {pr['z']:.1f}, "
                         f"p {pr['p']:.3f})")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def corpus_pieces(corpus, styles=None, fps: float = 25.0, progress=None
                  ) -> dict[str, list[PieceStreams]]:
    """:func:`piece_streams` of every danced piece of a loaded corpus with music and capture,
    grouped by style (``styles``: only those).  ``progress()`` is called per piece."""
    from livedance.audio.features import MFCC
    from livedance.learn.features import SR, song_features

    mfcc_fps = MFCC(SR).fps
    cache: dict = {}
    out: dict[str, list[PieceStreams]] = {}
    for p in corpus.performances:
        if p.audio is None or not p.figures or (styles and p.style not in styles):
            continue
        mf = song_features(p.audio, ("mfcc",), SR)["mfcc"]
        ps = piece_streams(corpus, p, mf, mfcc_fps, fps, cache)
        if ps is not None:
            out.setdefault(p.style, []).append(ps)
        if progress:
            progress()
    return out
