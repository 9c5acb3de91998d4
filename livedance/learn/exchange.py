"""Exchangeable figures model X (thesis §6.2.4).

Per piece: the melodic similarity ``s_ij`` of two measures is the DTW match score of their
chroma matrices (mean local distance along the best warping path); the affinity is
``y_ij = exp(−s_ij)`` (``y_ii = 0``); Ng–Jordan–Weiss spectral clustering groups the measures,
with the number of clusters chosen by the mean silhouette.  Figures danced on measures of the
same cluster (anywhere in the corpus) form the exchangeable group ``G_j`` of each figure.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import eigh

from livedance.motion.generate import resample_rows


def dtw_scores(mats: np.ndarray) -> np.ndarray:
    """Pairwise DTW match scores of ``mats (M, n, d)`` → symmetric ``(M, M)``, zero diagonal.

    Local distance: Euclidean distance between frames divided by ``sqrt(d)``; steps (1,0), (0,1),
    (1,1); the score is the accumulated distance divided by ``2n`` (the path-length
    normalisation of the symmetric step pattern).  Vectorised over all pairs.
    """
    M, n, d = mats.shape
    iu, ju = np.triu_indices(M, 1)
    S = np.zeros((M, M))
    if len(iu) == 0:
        return S
    out = np.empty(len(iu))
    for c0 in range(0, len(iu), 4096):
        a, b = iu[c0:c0 + 4096], ju[c0:c0 + 4096]
        diff = mats[a][:, :, None, :] - mats[b][:, None, :, :]
        C = np.sqrt((diff**2).sum(-1) / d)  # (P, n, n)
        D = np.full((len(a), n + 1, n + 1), np.inf)
        D[:, 0, 0] = 0.0
        for i in range(1, n + 1):
            # row recursion: diagonal/vertical first, then the horizontal running minimum
            v = np.minimum(D[:, i - 1, 1:], D[:, i - 1, :-1]) + C[:, i - 1, :]
            row = np.empty_like(v)
            row[:, 0] = v[:, 0]
            for j in range(1, n):
                row[:, j] = np.minimum(v[:, j], row[:, j - 1] + C[:, i - 1, j])
            D[:, i, 1:] = row
        out[c0:c0 + 4096] = D[:, n, n] / (2 * n)
    S[iu, ju] = out
    S[ju, iu] = out
    return S


def njw_embedding(Y: np.ndarray, k: int) -> np.ndarray:
    """Ng–Jordan–Weiss: rows of the top-``k`` eigenvectors of ``D^-½ Y D^-½``, unit-normalised."""
    deg = Y.sum(axis=1)
    dinv = 1.0 / np.sqrt(np.maximum(deg, 1e-12))
    L = dinv[:, None] * Y * dinv[None, :]
    n = len(Y)
    _, V = eigh(L, subset_by_index=[n - k, n - 1])
    return V / np.maximum(np.linalg.norm(V, axis=1, keepdims=True), 1e-12)


def spectral_clusters(S: np.ndarray, max_clusters: int = 8, random_state: int = 0
                      ) -> tuple[np.ndarray, int, float]:
    """Cluster by NJW on ``exp(−S)``; k in 2..max by mean silhouette on ``S``.

    Returns ``(labels (M,), k, silhouette)``; fewer than 3 items → one cluster.
    """
    from sklearn.cluster import KMeans
    from sklearn.metrics import silhouette_score

    M = len(S)
    if M < 3:
        return np.zeros(M, dtype=int), 1, 0.0
    Y = np.exp(-S)
    np.fill_diagonal(Y, 0.0)
    best = (np.zeros(M, dtype=int), 1, -1.0)
    for k in range(2, min(max_clusters, M - 1) + 1):
        E = njw_embedding(Y, k)
        lab = KMeans(k, n_init=4, random_state=random_state).fit_predict(E)
        if len(set(lab)) < 2:
            continue
        sil = float(silhouette_score(S, lab, metric="precomputed"))
        if sil > best[2]:
            best = (lab, k, sil)
    return best


class ExchangeableFigures:
    """X: exchangeable groups ``G_j`` from per-piece measure clustering.

    Parameters
    ----------
    n_frames: each measure's chroma matrix is time-normalised to this many frames before DTW.
    max_clusters: largest number of clusters tried per piece.
    min_count: two figures are exchangeable when they share a cluster on at least this many
        measure pairs (1 = the thesis' rule) ...
    min_lift: ... and at least ``min_lift`` times as often as chance (clusters of the same
        sizes drawn at random).  ``0`` is the thesis' rule; with only 2–3 clusters per piece
        and ~20 figures per piece it makes nearly every pair of a style exchangeable, so the
        default asks for 1.5× chance.

    Fitted: ``labels_``, ``indicator_ (N, N)`` bool (``x_j(i)`` = ``indicator_[j, i]``),
    ``counts_ (N, N)`` co-clustered measure pairs, ``lift_`` their ratio to chance,
    ``n_clusters_`` per piece.
    """

    def __init__(self, n_frames: int = 12, max_clusters: int = 8, min_count: int = 1,
                 min_lift: float = 1.5, random_state: int = 0):
        self.n_frames = n_frames
        self.max_clusters = max_clusters
        self.min_count = min_count
        self.min_lift = min_lift
        self.random_state = random_state

    def fit(self, pieces: list[tuple[list[np.ndarray], list[str]]]) -> ExchangeableFigures:
        """``pieces[k] = (measure chroma matrices (n_i, 12), figure label of each measure)``."""
        labels = sorted({lab for _, labs in pieces for lab in labs})
        pos = {lab: i for i, lab in enumerate(labels)}
        N = len(labels)
        counts = np.zeros((N, N))
        expected = np.zeros((N, N))
        self.n_clusters_ = []
        for mats, labs in pieces:
            if not mats:
                self.n_clusters_.append(0)
                continue
            A = np.stack([resample_rows(m, self.n_frames) for m in mats])
            S = dtw_scores(A)
            cl, k, _ = spectral_clusters(S, self.max_clusters, self.random_state)
            self.n_clusters_.append(k)
            idx = np.array([pos[lab] for lab in labs])
            n_i = np.bincount(idx, minlength=N).astype(float)
            frac2 = (np.bincount(cl, minlength=k) / len(cl)) ** 2
            expected += np.outer(n_i, n_i) * frac2.sum()
            for c in range(k):
                members = idx[cl == c]
                if len(members) == 0:
                    continue
                h = np.bincount(members, minlength=N).astype(float)
                counts += np.outer(h, h)
        self.labels_ = labels
        self.counts_ = counts
        with np.errstate(divide="ignore", invalid="ignore"):
            self.lift_ = np.where(expected > 0, counts / expected, 0.0)
        ind = (counts >= self.min_count) & (self.lift_ >= self.min_lift)
        np.fill_diagonal(ind, True)
        self.indicator_ = ind
        return self

    def group(self, label: str) -> list[str]:
        """``G_j``: the figures exchangeable with ``label`` (itself included)."""
        if label not in self.labels_:
            return [label]
        j = self.labels_.index(label)
        return [self.labels_[i] for i in np.flatnonzero(self.indicator_[j])]

    def exchangeable(self, a: str, b: str) -> bool:
        if a == b:
            return True
        if a not in self.labels_ or b not in self.labels_:
            return False
        return bool(self.indicator_[self.labels_.index(a), self.labels_.index(b)])
