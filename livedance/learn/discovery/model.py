"""The parallel left-to-right HMM of Fig. 2.3 (thesis §2.1–2.2, §4.1): training, decoding
and the streaming segmenter.

:class:`ParallelHMM` has ``n_branches`` branches λ_1..λ_M, each a
:class:`~livedance.learn.hmm.LeftToRightHMM` of ``n_states`` states (the one shared builder),
entered at their first state and left from their last.  Viterbi decoding of a feature stream
through it (eq. 4.2) cuts the stream into segments ε_l, each explained by one branch m_l; the
frame labels ℓ_t (eq. 4.4) are the branch of the segment holding frame t.

Training is unsupervised (the thesis used HTK, which it does not describe): the standardised
(optionally whitened-PCA) frames are cut into chunks of ``2 × n_states`` frames, the chunks are
clustered (k-means on the means of their two halves) and each cluster seeds a branch by uniform
segmentation; then segmental k-means (Viterbi training) alternates (a) a Viterbi segmentation
of every stream through the whole parallel model and (b) re-estimation of every state's
Gaussian and self-loop, the branch priors and the last states' exits from that alignment, until
the per-frame log-likelihood α stops improving.  A branch left without segments is re-seeded
with half of the largest branch's segments.

Streaming: :class:`OnlineSegmenter` runs the same Viterbi frame by frame (convergence-point
traceback): block-by-block feeding gives exactly the whole-stream segmentation, and each
segment comes out as soon as every surviving path agrees on it.
"""

from __future__ import annotations

import numpy as np

from livedance.learn.discovery.viterbi import (
    ENTER,
    NEG,
    Segmentation,
    back_one,
    end_state,
    predecessors,
    segment_rows,
    viterbi_step,
)
from livedance.learn.hmm import LeftToRightHMM, kmeans, span_logliks, stack_models
from livedance.stream import Stage

__all__ = ["OnlineSegmenter", "ParallelHMM"]


class ParallelHMM:
    """Parallel left-to-right HMM for unsupervised temporal segmentation (Fig. 2.3, §4.1).

    Parameters
    ----------
    n_branches : int
        M, the number of recurrent patterns.
    n_states : int
        N, states per branch, each one diagonal Gaussian (a pattern lasts at least N frames).
    n_components : int or None
        Principal components the standardised frames are projected on (whitened) before
        modelling; ``None`` keeps all features.
    min_covar : float
        Variance floor (standardised units).
    n_iter : int
        Segmental re-estimation rounds at most.
    tol : float
        Stop when α gains less than this (nats per frame).
    random_state : int
        Seed of the k-means initialisation.

    Attributes
    ----------
    mean_, scale_ : ndarray, shape (d,)
        Standardisation of the input frames.
    components_ : ndarray, shape (k, d)
        Projection (whitened principal components, or the identity).
    branches_ : list of M LeftToRightHMM
        The branches λ_m.
    log_prior_ : ndarray, shape (M,)
        Log probability of entering each branch.
    log_stay_last_, log_exit_ : ndarray, shape (M,)
        Log probabilities of staying in / leaving each branch's last state.
    history_ : list of float
        α (nats per frame) after every round.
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
        C = kmeans(D, self.n_branches, rng, n_iter=20)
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
        return np.maximum(stay, NEG), np.maximum(nxt, NEG)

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
        final = np.full((P, M, N), NEG)
        d = np.full((P, M, N), NEG)
        d[:, :, 0] = self.log_prior_
        d += lb[0]
        codes[0] = ENTER
        off = np.zeros(P)
        for t in range(1, Tm):
            done = lens == t  # streams whose last frame was t - 1
            if done.any():
                final[done] = d[done]
            top = d.max(axis=(1, 2))  # rescale; the offset goes to ``off``
            d = np.maximum(d - top[:, None, None], NEG)
            off += np.where(t < lens, top, 0.0)
            d, codes[t], froms[t] = viterbi_step(d, lb[t], stay, nxt, self.log_exit_,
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
        m, i = end_state(d)
        score = float(d[m, i]) + offset
        labels = np.empty(T, dtype=int)
        states = np.empty(T, dtype=int)
        entered = np.zeros(T, dtype=bool)
        for t in range(T - 1, -1, -1):
            labels[t], states[t] = m, i
            c = int(codes[t, m, i])
            entered[t] = c == ENTER
            if t:
                m, i = back_one(c, froms[t], m, i, N)
        return Segmentation(labels, states, segment_rows(labels, entered), score)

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
        """A streaming segmenter (:class:`OnlineSegmenter`) on this model."""
        return OnlineSegmenter(self)


class OnlineSegmenter(Stage):
    """Streaming Viterbi through a :class:`ParallelHMM` (a :class:`~livedance.stream.Stage`).

    :meth:`process_online` takes frames ``(n, d)`` and returns the segments ``(k, 3)``
    ``[start, end, branch]`` (frames from the start of the stream, end exclusive) that every
    surviving path now agrees on (convergence-point traceback); :meth:`finish` ends the stream
    and returns the segments held back until then, so that all of them together are the
    segments of :meth:`ParallelHMM.segment` on the whole stream (:meth:`process`).  After
    :meth:`finish`, :meth:`result` gives the whole :class:`Segmentation` (labels, states,
    segments, log-likelihood), identical to :meth:`ParallelHMM.segment`.  The work per block
    grows only with the frames not yet agreed on (the agreed labels are kept, one int per
    frame, for the result).

    Parameters
    ----------
    model : ParallelHMM
        A fitted model.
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
        self._result: Segmentation | None = None  # the whole stream's, after finish()

    def _feed(self, lb: np.ndarray) -> None:
        m = self.model
        for row in lb:
            if self._d is None:
                d = np.full((1, m.n_branches, m.n_states), NEG)
                d[0, :, 0] = m.log_prior_
                self._d = d + row[None]
                self._codes.append(np.full(row.shape, ENTER, dtype=np.int8))
                self._froms.append(0)
                continue
            top = self._d.max()
            self._d = np.maximum(self._d - top, NEG)
            self._off += top
            self._d, code, frm = viterbi_step(self._d, row[None], self._stay, self._next,
                                              m.log_exit_, m.log_prior_)
            self._codes.append(code[0])
            self._froms.append(int(frm[0]))

    def process_online(self, X: np.ndarray) -> np.ndarray:
        """Feed the next frames ``(n, d)`` (the model's input space); return the newly agreed
        segments ``(k, 3)`` ``[start, end, branch]`` (frame indices from the start of the
        stream)."""
        X = np.asarray(X, float)
        if len(X):
            self._feed(self.model.frame_loglik(self.model.transform(X)))
            self.t += len(X)
            self._commit()
        return self._agreed()

    def _commit(self) -> None:
        n = len(self._codes)
        if n < 2:
            return
        N = self.model.n_states
        bm, bi = np.nonzero(self._d[0] > NEG / 2)
        k = n - 1
        while k > 0:
            c = self._codes[k][bm, bi]
            bm, bi = predecessors(c, self._froms[k], bm, bi, N)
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
            ent.append(c == ENTER)
            m, i = back_one(c, self._froms[t], m, i, N)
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
        """The segments agreed and not yet returned ``(k, 3)``; forgets them."""
        out = np.array(self._closed, dtype=int).reshape(-1, 3)
        self._closed = []
        return out

    def finish(self) -> np.ndarray:
        """End the stream: commit the best path (into a branch's last state where possible);
        return the segments ``(k, 3)`` not returned yet (the last one included)."""
        score = 0.0
        if self._d is not None:  # the last frame is always pending: commit the best path
            m, i = end_state(self._d[0])
            score = float(self._d[0, m, i]) + self._off
            self._fix(len(self._codes) - 1, m, i)
        labels = np.asarray(self._labels, dtype=int)
        self._result = Segmentation(labels, np.asarray(self._states, dtype=int),
                                    segment_rows(labels, np.asarray(self._entered, dtype=bool)),
                                    score)
        if self._open is not None:  # the last segment ends with the stream
            self._closed.append((self._open[0], len(labels), self._open[1]))
        out = self._agreed()
        self._open = None
        return out

    def result(self) -> Segmentation:
        """The whole stream's :class:`Segmentation` (after :meth:`finish`): identical to
        :meth:`ParallelHMM.segment` on it."""
        if self._result is None:
            raise RuntimeError("the stream has not been finished: call finish() first")
        return self._result

    def segment(self, X: np.ndarray) -> Segmentation:
        """Segment a whole stream ``(T, d)``: :meth:`process`, then :meth:`result`."""
        self.process(X)
        return self.result()
