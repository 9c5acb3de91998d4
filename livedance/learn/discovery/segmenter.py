"""Streaming Viterbi segmentation through a :class:`~livedance.learn.discovery.model.ParallelHMM`
(convergence-point traceback): block-by-block feeding gives exactly the whole-stream
segmentation, and each segment comes out as soon as every surviving path agrees on it."""

from __future__ import annotations

from typing import TYPE_CHECKING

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
from livedance.stream import Stage

if TYPE_CHECKING:  # for the annotations only: the model module imports this one
    from livedance.learn.discovery.model import ParallelHMM

__all__ = ["OnlineSegmenter"]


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
