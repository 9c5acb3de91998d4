"""Segment-length consistency of tracked markers: catching a marker that follows the wrong blob.

A marker that locks onto another marker of its paint, or onto a patch of the body, can stay
consistent with its own prediction and its views (two views leave no residual along their
epipolar line) while it is far from where it should be.  What it cannot keep is its distance to
the markers on the same body segment: a wrist marker stays a forearm's length from its elbow
marker.  :class:`SegmentCheck` learns each paired markers' distance from the first confident
frames of a take and, per frame, names the markers whose distances to their segment neighbours
break it (:meth:`SegmentCheck.blame`); the tracker then treats them as not seen.

A violated pair has two ends; the one blamed is the one with less support (fewer of its own
pairs satisfied, more violated), ties broken by how far each is from its own prediction.  The
blamed marker is set aside and the rest checked again, until no pair is violated.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from livedance.errors import LivedanceError


class SegmentCheck:
    """Learnt segment lengths between marker pairs and the check of a frame against them.

    Parameters
    ----------
    names : list of the M marker names
    segments : sequence of ``(name_a, name_b, tolerance_m)``; pairs naming a marker that is not
        in ``names`` are skipped (so a joint-set table serves a subset of its markers)
    tol_scale : float, every tolerance is multiplied by this
    learn_frames : int, a pair's length is the median of its distance over this many
        confident frames (the first ones of the take), then fixed

    Attributes
    ----------
    pairs : ndarray of int, shape (S, 2), marker indices of the S pairs
    tol : ndarray, shape (S,), m, allowed deviation of each pair's distance from its length
    length : ndarray, shape (S,), m, the learnt lengths (NaN until a pair was seen confidently)
    """

    def __init__(self, names: Sequence[str], segments: Sequence[tuple[str, str, float]],
                 tol_scale: float = 1.0, learn_frames: int = 15):
        idx = {n: i for i, n in enumerate(names)}
        pairs, tol = [], []
        for a, b, t in segments:
            if a in idx and b in idx:
                if a == b:
                    raise LivedanceError(f"segment {a}-{b}: a marker cannot pair with itself")
                pairs.append((idx[a], idx[b]))
                tol.append(float(t) * tol_scale)
        self.n_markers = len(names)
        self.pairs = np.array(pairs, int).reshape(-1, 2)
        self.tol = np.array(tol, float)
        self.learn_frames = int(learn_frames)
        self.reset()

    def reset(self) -> None:
        """Forget the learnt lengths (a new take)."""
        s = len(self.pairs)
        self.length = np.full(s, np.nan)
        self._samples = np.full((s, max(self.learn_frames, 1)), np.nan)
        self._n = np.zeros(s, int)

    def __len__(self) -> int:
        return len(self.pairs)

    def distances(self, X: np.ndarray) -> np.ndarray:
        """Distances (S,) m of every pair's markers at positions ``X`` (M, 3) m (NaN where
        either is unknown)."""
        if not len(self.pairs):
            return np.zeros(0)
        return np.linalg.norm(X[self.pairs[:, 0]] - X[self.pairs[:, 1]], axis=1)

    def learn(self, X: np.ndarray, confident: np.ndarray) -> None:
        """Add a frame's distances to the pairs whose two markers are both ``confident`` (M,)
        bool at ``X`` (M, 3) m, until each pair holds ``learn_frames`` samples; the length is
        their running median."""
        if not len(self.pairs):
            return
        ok = (confident[self.pairs[:, 0]] & confident[self.pairs[:, 1]]
              & (self._n < self.learn_frames))
        if not ok.any():
            return
        d = self.distances(X)
        for s in np.nonzero(ok & np.isfinite(d))[0]:
            self._samples[s, self._n[s]] = d[s]
            self._n[s] += 1
            self.length[s] = float(np.median(self._samples[s, :self._n[s]]))

    def violated(self, X: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(checked, bad)`` (S,) bool: the pairs with a learnt length whose two markers are
        ``ok`` (M,) bool, and those of them whose distance at ``X`` (M, 3) m is further from
        the length than the tolerance."""
        if not len(self.pairs):
            return np.zeros(0, bool), np.zeros(0, bool)
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        chk = ok[a] & ok[b] & np.isfinite(self.length)
        with np.errstate(invalid="ignore"):
            bad = chk & (np.abs(self.distances(X) - self.length) > self.tol)
        return chk, bad

    def consistent(self, i: int, x: np.ndarray, X: np.ndarray, ok: np.ndarray) -> bool:
        """Whether marker ``i`` at ``x`` (3,) m keeps the lengths of its pairs with the other
        ``ok`` (M,) bool markers at ``X`` (M, 3) m (True when none can be checked)."""
        Xi = X.copy()
        Xi[i] = x
        oki = ok.copy()
        oki[i] = True
        mine = (self.pairs[:, 0] == i) | (self.pairs[:, 1] == i)
        _, bad = self.violated(Xi, oki)
        return not np.any(bad & mine)

    def pull(self, X: np.ndarray, ok: np.ndarray, which: np.ndarray) -> np.ndarray:
        """Positions ``(M, 3)`` m with the markers ``which`` (M,) bool moved onto the spheres
        their pairs with the ``ok`` (M,) bool markers allow.

        A marker carried by its prediction, whose distance to a placed segment neighbour has
        left the tolerance, is moved radially to the nearest point at the learnt length (pair
        by pair, in the table's order): a wrist's prediction stays a forearm from the elbow that
        is seen, so its search windows stay where the wrist can be.
        """
        Y = X.copy()
        for s, (a, b) in enumerate(self.pairs):
            if not np.isfinite(self.length[s]):
                continue
            for i, j in ((a, b), (b, a)):
                if not (which[i] and ok[j]) or not np.all(np.isfinite(Y[[i, j]])):
                    continue
                d = Y[i] - Y[j]
                n = float(np.linalg.norm(d))
                if n > 1e-9 and abs(n - self.length[s]) > self.tol[s]:
                    Y[i] = Y[j] + d * (self.length[s] / n)
        return Y

    def blame(self, X: np.ndarray, ok: np.ndarray, score: np.ndarray | None = None
              ) -> np.ndarray:
        """The markers to set aside so that no checked pair is violated.

        Parameters
        ----------
        X : ndarray, shape (M, 3), m, this frame's positions
        ok : ndarray of bool, shape (M,), the markers placed this frame (the only ones checked)
        score : ndarray, shape (M,), optional: how unlikely each placement is otherwise (e.g.
            its squared Mahalanobis distance from the prediction); breaks ties

        Returns
        -------
        flagged : ndarray of bool, shape (M,)

        Repeatedly, among the markers of violated pairs, the one with most violated and fewest
        satisfied pairs (then the largest ``score``) is flagged and left out of the check.
        """
        M = self.n_markers
        flagged = np.zeros(M, bool)
        if not len(self.pairs):
            return flagged
        ok = ok.copy()
        score = np.zeros(M) if score is None else np.nan_to_num(score, nan=0.0, posinf=1e12)
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        for _ in range(M):
            chk, bad = self.violated(X, ok)
            if not bad.any():
                break
            nbad = np.bincount(a[bad], minlength=M) + np.bincount(b[bad], minlength=M)
            good = chk & ~bad
            ngood = np.bincount(a[good], minlength=M) + np.bincount(b[good], minlength=M)
            cand = np.nonzero(nbad > 0)[0]
            key = [(int(nbad[i] - ngood[i]), float(score[i])) for i in cand]
            i = int(cand[max(range(len(cand)), key=key.__getitem__)])
            flagged[i] = True
            ok[i] = False
        return flagged


__all__ = ["SegmentCheck"]
