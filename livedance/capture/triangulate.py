"""Multi-view triangulation of one marker (thesis §3.1.2): linear least squares from every
view that sees it, refined by reprojection error, with outlier views dropped.

Observations are first undistorted into normalised image coordinates (``x/z``, ``y/z`` of
the camera ray), so the geometry below is that of ideal pinhole cameras ``[R | t]``;
residuals are scaled back to pixels by each camera's focal length.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np


@dataclass
class Rig:
    """The geometry triangulation needs: ``R`` (N, 3, 3), ``t`` (N, 3) m (world -> camera)
    and ``focal`` (N,) px."""

    R: np.ndarray
    t: np.ndarray
    focal: np.ndarray

    @classmethod
    def from_calibration(cls, calib) -> Rig:
        """The rig of a :class:`~livedance.capture.calib.Calibration`'s cameras."""
        return cls(np.stack([c.R for c in calib]), np.stack([c.t for c in calib]),
                   np.array([c.focal for c in calib]))

    @property
    def P(self) -> np.ndarray:
        """Normalised projection matrices ``[R | t]``, shape (N, 3, 4)."""
        return np.concatenate([self.R, self.t[:, :, None]], axis=2)


def dlt(P: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linear least-squares point from ``k >= 2`` views.

    Parameters
    ----------
    P : ndarray, shape (k, 3, 4), normalised projection matrices
    x : ndarray, shape (k, 2), normalised image points

    Returns
    -------
    X : ndarray, shape (3,), the point minimising the algebraic error of ``x × (P X) = 0``
    """
    A = np.concatenate([x[:, 0:1] * P[:, 2] - P[:, 0], x[:, 1:2] * P[:, 2] - P[:, 1]], axis=0)
    # inhomogeneous LS: A[:, :3] X = -A[:, 3]; rows scaled to unit norm for conditioning
    A = A / np.linalg.norm(A[:, :3], axis=1, keepdims=True)
    X, *_ = np.linalg.lstsq(A[:, :3], -A[:, 3], rcond=None)
    return X


def residuals(rig: Rig, X: np.ndarray, x: np.ndarray, views: np.ndarray) -> np.ndarray:
    """Reprojection error (px) of ``X`` (3,) in each of ``views`` against ``x`` (k, 2)
    normalised points; ``inf`` where the point is behind a camera."""
    Xc = np.einsum("kij,j->ki", rig.R[views], X) + rig.t[views]
    z = Xc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.linalg.norm(Xc[:, :2] / z[:, None] - x, axis=1) * rig.focal[views]
    return np.where(z > 1e-6, e, np.inf)


def refine(rig: Rig, X: np.ndarray, x: np.ndarray, views: np.ndarray, iters: int = 4
           ) -> np.ndarray:
    """Gauss-Newton on the squared reprojection error (px²) of ``X`` over ``views``."""
    R, t, f = rig.R[views], rig.t[views], rig.focal[views]
    for _ in range(iters):
        Xc = np.einsum("kij,j->ki", R, X) + t
        z = Xc[:, 2]
        if np.any(z <= 1e-6):
            break
        u = Xc[:, :2] / z[:, None]
        r = ((u - x) * f[:, None]).reshape(-1)
        # d(u)/d(Xc) = [[1/z, 0, -x/z²], [0, 1/z, -y/z²]]; d(Xc)/dX = R
        J = np.zeros((len(views), 2, 3))
        J[:, 0, 0] = 1 / z
        J[:, 1, 1] = 1 / z
        J[:, 0, 2] = -u[:, 0] / z
        J[:, 1, 2] = -u[:, 1] / z
        J = np.einsum("kab,kbc->kac", J, R) * f[:, None, None]
        J = J.reshape(-1, 3)
        step, *_ = np.linalg.lstsq(J, -r, rcond=None)
        X = X + step
        if np.linalg.norm(step) < 1e-7:
            break
    return X


@dataclass
class Triangulated:
    """One marker's triangulation: ``X`` (3,) m (NaN when fewer than two consistent views),
    ``used`` (N,) bool views kept, ``residual_px`` RMS reprojection error over them."""

    X: np.ndarray
    used: np.ndarray
    residual_px: float


def triangulate(rig: Rig, x: np.ndarray, max_residual_px: float = 3.0, min_views: int = 2
                ) -> Triangulated:
    """Triangulate from every view with an observation, dropping outlier views.

    Parameters
    ----------
    x : ndarray, shape (N, 2), normalised image points, NaN where the marker is not seen
    max_residual_px : a view whose reprojection error exceeds this is an outlier

    All views are tried first (linear LS, then refined); if some view's residual exceeds
    ``max_residual_px``, the largest consensus is found among the two-view solutions (each
    pair's point, and the views within the threshold of it), refined on its inliers.  With only
    two views that disagree there is no telling which is wrong: the marker is not placed.
    """
    n = len(x)
    seen = np.nonzero(np.all(np.isfinite(x), axis=1))[0]
    none = Triangulated(np.full(3, np.nan), np.zeros(n, bool), float("nan"))
    if len(seen) < min_views:
        return none
    P = rig.P
    X = refine(rig, dlt(P[seen], x[seen]), x[seen], seen)
    e = residuals(rig, X, x[seen], seen)
    if np.all(e <= max_residual_px):
        used = np.zeros(n, bool)
        used[seen] = True
        return Triangulated(X, used, float(np.sqrt(np.mean(e ** 2))))
    if len(seen) < 3:
        return none
    best, best_key = None, None
    for i, j in combinations(seen, 2):
        pair = np.array([i, j])
        Xp = dlt(P[pair], x[pair])
        ep = residuals(rig, Xp, x[seen], seen)
        inl = seen[ep <= max_residual_px]
        if len(inl) < 2:
            continue
        key = (len(inl), -float(np.sum(np.minimum(ep, max_residual_px) ** 2)))
        if best_key is None or key > best_key:
            best, best_key = inl, key
    if best is None:
        return none
    for _ in range(2):  # refine on the consensus, then re-collect its inliers once
        X = refine(rig, dlt(P[best], x[best]), x[best], best)
        e_all = residuals(rig, X, x[seen], seen)
        new = seen[e_all <= max_residual_px]
        if len(new) < 2 or np.array_equal(new, best):
            break
        best = new
    e = residuals(rig, X, x[best], best)
    if len(best) < min_views or np.any(e > max_residual_px):
        return none
    used = np.zeros(n, bool)
    used[best] = True
    return Triangulated(X, used, float(np.sqrt(np.mean(e ** 2))))


def triangulate_many(rig: Rig, x: np.ndarray, max_residual_px: float = 3.0, min_views: int = 2,
                     iters: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`triangulate` for M markers at once.

    Parameters
    ----------
    x : ndarray, shape (M, N, 2), normalised image points, NaN where a marker is not seen

    Returns
    -------
    X : ndarray, shape (M, 3), metres (NaN where not placed)
    used : ndarray of bool, shape (M, N)
    residual_px : ndarray, shape (M,), RMS reprojection error over the used views

    The all-view solution (linear least squares, then Gauss-Newton) is computed for every
    marker together; only the markers with an outlier view go through :func:`triangulate`'s
    consensus search one by one.
    """
    M, N = x.shape[:2]
    w = np.all(np.isfinite(x), axis=2)                              # (M, N)
    X = np.full((M, 3), np.nan)
    used = np.zeros((M, N), bool)
    res = np.full(M, np.nan)
    ok = w.sum(axis=1) >= min_views
    if not ok.any():
        return X, used, res
    idx = np.nonzero(ok)[0]
    xs, ws = np.where(w[idx, :, None], x[idx], 0.0), w[idx].astype(float)
    P = rig.P                                                       # (N, 3, 4)
    A1 = xs[..., 0:1] * P[None, :, 2] - P[None, :, 0]               # (k, N, 4)
    A2 = xs[..., 1:2] * P[None, :, 2] - P[None, :, 1]
    A = np.concatenate([A1, A2], axis=1)                            # (k, 2N, 4)
    A = A / np.linalg.norm(A[..., :3], axis=2, keepdims=True)
    W = np.concatenate([ws, ws], axis=1)[..., None]                 # (k, 2N, 1)
    AtA = np.einsum("kri,krj->kij", A[..., :3] * W, A[..., :3])
    Atb = -np.einsum("kri,kr->ki", A[..., :3] * W, A[..., 3])
    Xk = np.linalg.solve(AtA + np.eye(3) * 1e-12, Atb[..., None])[..., 0]
    R, t, f = rig.R, rig.t, rig.focal
    for _ in range(iters):
        Xc = np.einsum("nij,kj->kni", R, Xk) + t[None]              # (k, N, 3)
        z = np.where(Xc[..., 2] > 1e-6, Xc[..., 2], 1e-6)
        u = Xc[..., :2] / z[..., None]
        r = (u - xs) * f[None, :, None] * ws[..., None]             # (k, N, 2)
        J = np.zeros(Xc.shape[:2] + (2, 3))
        J[..., 0, 0] = 1 / z
        J[..., 1, 1] = 1 / z
        J[..., 0, 2] = -u[..., 0] / z
        J[..., 1, 2] = -u[..., 1] / z
        J = np.einsum("knab,nbc->knac", J, R) * (f[None, :, None, None] * ws[..., None, None])
        JtJ = np.einsum("knai,knaj->kij", J, J)
        Jtr = np.einsum("knai,kna->ki", J, r)
        Xk = Xk - np.linalg.solve(JtJ + np.eye(3) * 1e-9, Jtr[..., None])[..., 0]
    Xc = np.einsum("nij,kj->kni", R, Xk) + t[None]
    z = Xc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.linalg.norm(Xc[..., :2] / z[..., None] - xs, axis=2) * f[None]
    e = np.where(z > 1e-6, e, np.inf)
    good = np.all((e <= max_residual_px) | ~w[idx], axis=1)
    gi = idx[good]
    X[gi] = Xk[good]
    used[gi] = w[gi]
    eg = np.where(w[gi], e[good], 0.0)
    res[gi] = np.sqrt((eg ** 2).sum(axis=1) / w[gi].sum(axis=1))
    for i in idx[~good]:
        tr = triangulate(rig, x[i], max_residual_px, min_views)
        X[i], used[i], res[i] = tr.X, tr.used, tr.residual_px
    return X, used, res
