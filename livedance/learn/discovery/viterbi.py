"""Viterbi through the parallel HMM: one frame's step for many streams, the back-step of one
state, the best final state and the segments of a labelling.

A state is ``(m, i)``: state ``i`` of branch ``m`` (``M`` branches of ``N`` states).  How each
state was reached after a frame is one code: :data:`STAY` (self-loop), :data:`NEXT` (from state
``i - 1``) or :data:`ENTER` (a branch entered at its first state from the last state of the
branch ``frm``); the whole-stream decoder (:meth:`ParallelHMM.segment_many`) and the streaming
one (:class:`~livedance.learn.discovery.model.OnlineSegmenter`) share these helpers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ENTER", "NEG", "NEXT", "STAY", "Segmentation", "back_one", "end_state",
           "predecessors", "segment_rows", "viterbi_step"]

#: log-probability of an impossible state (finite, so that sums stay finite)
NEG = -1e300
#: how a state was reached: its self-loop, from the previous state, entered from a last state
STAY, NEXT, ENTER = 0, 1, 2


@dataclass
class Segmentation:
    """Viterbi segmentation of one stream (eqs. 4.2–4.4).

    Attributes
    ----------
    labels : ndarray, shape (T,), int
        Branch of every frame (ℓ_t, eq. 4.4).
    states : ndarray, shape (T,), int
        State within the branch of every frame.
    segments : ndarray, shape (L, 3), int
        Rows ``[start, end, branch]`` (frames, end exclusive): the segments ε_l and m_l.
    loglik : float
        log P(F | Λ) of the best path (nats).
    """

    labels: np.ndarray
    states: np.ndarray
    segments: np.ndarray
    loglik: float


def viterbi_step(d: np.ndarray, lb: np.ndarray, stay: np.ndarray, nxt: np.ndarray,
                 log_exit: np.ndarray, log_prior: np.ndarray):
    """One Viterbi frame for ``P`` streams at once.

    Parameters
    ----------
    d : ndarray, shape (P, M, N)
        Scores after the previous frame (nats).
    lb : ndarray, shape (P, M, N)
        This frame's emission log-densities.
    stay : ndarray, shape (M, N)
        Log self-loop probabilities.
    nxt : ndarray, shape (M, N - 1)
        Log probabilities of moving to the next state.
    log_exit, log_prior : ndarray, shape (M,)
        Log probability of leaving each branch's last state, of entering each branch.

    Returns
    -------
    new : ndarray, shape (P, M, N)
        The new scores.
    code : ndarray, shape (P, M, N), int8
        How each state was reached (:data:`STAY`, :data:`NEXT`, :data:`ENTER`).
    frm : ndarray, shape (P,), int
        The branch whose last state an entered state came from.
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
    code[:, :, 0] = np.where(b0, ENTER, code[:, :, 0])
    return new + lb, code, frm


def back_one(code: int, frm: int, m: int, i: int, n_states: int) -> tuple[int, int]:
    """The state ``(m, i)`` one frame before state ``(m, i)`` of a branch of ``n_states``
    states, reached by ``code`` (from the last state of branch ``frm`` if :data:`ENTER`); the
    scalar form of :func:`predecessors`."""
    if code == ENTER:
        return int(frm), n_states - 1
    return m, (i if code == STAY else i - 1)


def end_state(d: np.ndarray) -> tuple[int, int]:
    """Best final state ``(m, i)`` of scores ``d`` ``(M, N)``: in a branch's last state where
    one is reachable, else anywhere."""
    N = d.shape[1]
    if d[:, N - 1].max() > NEG / 2:
        return int(np.argmax(d[:, N - 1])), N - 1
    m, i = np.unravel_index(int(np.argmax(d)), d.shape)
    return int(m), int(i)


def predecessors(code: np.ndarray, frm, bm: np.ndarray, bi: np.ndarray, n_states: int):
    """States one frame earlier of states ``(bm, bi)`` (int arrays of one shape) reached by
    ``code`` (their codes, same shape; ``frm`` the branch of an entered state's source).
    Returns ``(pm, pi)``, arrays of that shape."""
    pm = np.where(code == ENTER, frm, bm)
    pi = np.where(code == STAY, bi, np.where(code == NEXT, bi - 1, n_states - 1))
    return pm, pi


def segment_rows(labels: np.ndarray, entered: np.ndarray) -> np.ndarray:
    """Segment rows ``[start, end, branch]`` ``(L, 3)`` from frame labels ``(T,)`` and
    segment-entry flags ``(T,)`` (the first frame always starts a segment)."""
    if len(labels) == 0:
        return np.zeros((0, 3), dtype=int)
    starts = np.flatnonzero(entered)
    if len(starts) == 0 or starts[0] != 0:
        starts = np.concatenate([[0], starts])
    ends = np.concatenate([starts[1:], [len(labels)]])
    return np.stack([starts, ends, labels[starts]], axis=1).astype(int).reshape(-1, 3)
