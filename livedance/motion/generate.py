"""HMM-based motion generation (thesis §6.3.2) and maximum-likelihood parameter generation.

Two generators turn a sequence of HMM states (with per-state Gaussians over static, Δ and Δ²
motion features) into joint-angle trajectories:

* :func:`mlpg` — Tokuda's maximum-likelihood parameter generation, the default: it finds the
  static trajectory ``c (T, D)`` whose windowed Δ/Δ² best fit the state statistics,
  ``argmax_c N(W c; μ, Σ)``, which is smooth by construction (no post-filtering), and can draw
  seeded variations from the trajectory posterior ``N(c*, (Wᵀ Σ⁻¹ W)⁻¹)``.
* :func:`thesis_generate` — the thesis' own method: expected state durations
  ``1/(1 − a_ii)`` (6.17), oversampling by ``K``, Gaussian sampling per state, down-sampling,
  adding the figure's mean trajectory; :func:`smooth_boundaries` then blends figure boundaries
  by cubic interpolation within a Δ-neighbourhood.

Windows (must match the features the models were trained on, see :func:`dynamic_features`):
Δ c_t = (c_{t+1} − c_{t−1}) / 2 and Δ² c_t = c_{t+1} − 2 c_t + c_{t−1}, with the first and last
frame repeated at the edges.  Per-dimension (diagonal) precisions are used: full covariances are
reduced to their marginal variances, the usual HMM-synthesis approximation that keeps the solve
banded (pentadiagonal), i.e. O(T·D).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cholesky_banded, solve_banded, solveh_banded

#: Δ and Δ² windows (taps at offsets -1, 0, +1).
DELTA_WINDOWS = (np.array([-0.5, 0.0, 0.5]), np.array([1.0, -2.0, 1.0]))


def dynamic_features(x: np.ndarray, windows=DELTA_WINDOWS) -> np.ndarray:
    """``[x, Δx, Δ²x]`` of a trajectory ``(T, D)`` → ``(T, 3D)`` (edge frames repeated)."""
    x = np.asarray(x, dtype=np.float64)
    xp = np.concatenate([x[:1], x, x[-1:]])
    out = [x]
    for w in windows:
        out.append(w[0] * xp[:-2] + w[1] * xp[1:-1] + w[2] * xp[2:])
    return np.concatenate(out, axis=1)


def _normal_equations(means: np.ndarray, precs: np.ndarray, windows=DELTA_WINDOWS):
    """Banded ``A = Σ_w Wᵀ P W`` (upper form, ``(3, T, D)``) and ``b = Σ_w Wᵀ P μ`` ``(T, D)``.

    ``means``/``precs``: ``(T, n_windows + 1, D)``, stream 0 the statics.
    """
    T, S, D = means.shape
    ab = np.zeros((3, T, D))  # ab[2 + i - j, j] = A[i, j] for j - 2 <= i <= j
    b = np.zeros((T, D))
    # static stream: identity window
    ab[2] += precs[:, 0]
    b += precs[:, 0] * means[:, 0]
    t = np.arange(T)
    for s, w in enumerate(windows, start=1):
        p, pm = precs[:, s], precs[:, s] * means[:, s]
        idx = [np.clip(t + k, 0, T - 1) for k in (-1, 0, 1)]
        for k1 in range(3):
            np.add.at(b, idx[k1], w[k1] * pm)
            for k2 in range(3):
                i, j = idx[k1], idx[k2]
                up = i <= j
                np.add.at(ab, (2 + i[up] - j[up], j[up]), (w[k1] * w[k2]) * p[up])
    return ab, b


def mlpg(
    means: np.ndarray,
    variances: np.ndarray,
    windows=DELTA_WINDOWS,
    variation: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Maximum-likelihood trajectory from per-frame static/Δ/Δ² Gaussians.

    Parameters
    ----------
    means, variances: ``(T, 3, D)`` per output frame: stream 0 statics, 1 Δ, 2 Δ² (units of
        the features; ``np.inf`` variance = no constraint from that stream).
    variation: 0 gives the ML trajectory; ``v > 0`` adds ``v ×`` a draw from the trajectory
        posterior ``N(0, (Wᵀ Σ⁻¹ W)⁻¹)`` (seeded by ``rng``).

    Returns ``(T, D)``.  Every dimension needs some static information overall (a finite static
    variance somewhere), otherwise its level is undetermined: a tiny ridge (1e-9) keeps the
    system solvable and pins such dimensions near 0.
    """
    means = np.asarray(means, dtype=np.float64)
    var = np.asarray(variances, dtype=np.float64)
    if means.ndim != 3 or means.shape != var.shape or means.shape[1] != len(windows) + 1:
        raise ValueError(f"means/variances must be (T, {len(windows) + 1}, D), "
                         f"got {means.shape} and {var.shape}")
    precs = np.where(np.isfinite(var), 1.0 / np.maximum(var, 1e-12), 0.0)
    means = np.where(precs > 0, means, 0.0)
    ab, b = _normal_equations(means, precs, windows)
    ab[2] += 1e-9
    T, _, D = means.shape
    out = np.empty((T, D))
    if variation > 0 and rng is None:
        rng = np.random.default_rng()
    for d in range(D):  # D banded solves of size T: O(T·D) overall
        out[:, d] = solveh_banded(ab[:, :, d], b[:, d])
        if variation > 0:
            U = cholesky_banded(ab[:, :, d])  # A = Uᵀ U; upper banded, solve_banded's (0, 2)
            z = rng.standard_normal(T)
            out[:, d] += variation * solve_banded((0, 2), U, z)  # U x = z → x ~ N(0, A⁻¹)
    return out


def expected_durations(transmat: np.ndarray, n_frames: int) -> np.ndarray:
    """Distribute ``n_frames`` over the states by ``σ_i = 1/(1 − a_ii)`` (6.17).

    An absorbing state (``a_ii ≈ 1``, the last state of a left-to-right chain trained on
    whole segments) has no finite expected duration; it gets the median of the other states'.
    Largest-remainder rounding, every state at least one frame when ``n_frames ≥ n_states``.
    Returns ``(n_states,)`` int summing to ``n_frames``.
    """
    a = np.clip(np.nan_to_num(np.diag(np.asarray(transmat, dtype=float)), nan=1.0), 0.0, 1.0)
    absorbing = a > 0.999
    sigma = 1.0 / (1.0 - np.where(absorbing, 0.0, a))
    sigma[absorbing] = np.median(sigma[~absorbing]) if (~absorbing).any() else 1.0
    n = len(sigma)
    if n_frames < n:
        d = np.zeros(n, dtype=int)
        d[np.argsort(-sigma)[:n_frames]] = 1
        return d
    base = np.ones(n, dtype=int)
    share = sigma / sigma.sum() * (n_frames - n)
    d = base + np.floor(share).astype(int)
    rest = n_frames - d.sum()
    d[np.argsort(-(share - np.floor(share)))[:rest]] += 1
    return d


def thesis_generate(
    state_means: np.ndarray,
    state_covars: np.ndarray,
    transmat: np.ndarray,
    n_frames: int,
    mean_traj: np.ndarray,
    oversample: int = 4,
    variation: float = 1.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """The thesis' generator (§6.3.2) for one figure → ``(n_frames, D)``.

    ``state_means (P, 2D)`` / ``state_covars (P, 2D, 2D)``: Gaussians over ``[Δ, Δ²]`` of the D
    posture channels (as the thesis trains H^d); ``mean_traj (L, D)``: the figure's mean
    trajectory.  ``K = oversample``: ``K·n_frames`` frames are distributed over the states by
    (6.17), one Gaussian draw per frame (``variation`` scales the deviation from the state
    mean), then averaged down by ``K``.  The generated first differences are summed with the
    mean trajectory: the Δ draws' deviation from their state means is integrated (and
    detrended to vanish at both ends, so figures still join) and added to the mean trajectory,
    which carries the figure's shape; ``variation=0`` gives the mean trajectory itself.
    """
    rng = np.random.default_rng() if rng is None else rng
    mu = np.asarray(state_means, dtype=float)
    P, D2 = mu.shape
    D = D2 // 2
    K = max(1, int(oversample))
    dur = expected_durations(transmat, K * n_frames)
    states = np.repeat(np.arange(P), dur)
    L = np.linalg.cholesky(np.asarray(state_covars, dtype=float)
                           + 1e-9 * np.eye(D2)[None])  # (P, 2D, 2D)
    z = rng.standard_normal((len(states), D2))
    x = variation * np.einsum("tij,tj->ti", L[states], z)  # draws minus the state means
    x = x.reshape(n_frames, K, D2).mean(axis=1)  # down-sample by K
    base = resample_rows(np.asarray(mean_traj, dtype=float), n_frames)
    dev = np.cumsum(x[:, :D], axis=0)
    ramp = np.linspace(0.0, 1.0, n_frames)[:, None]
    dev = dev - dev[:1] - ramp * (dev[-1:] - dev[:1])
    return base + dev


def resample_rows(x: np.ndarray, n: int) -> np.ndarray:
    """Linear time-normalisation of ``(L, D)`` to ``(n, D)`` (end points kept)."""
    x = np.asarray(x, dtype=float)
    if len(x) == n:
        return x.copy()
    if len(x) == 1:
        return np.repeat(x, n, axis=0)
    src = np.linspace(0.0, len(x) - 1.0, n)
    i = np.minimum(np.floor(src).astype(int), len(x) - 2)
    f = (src - i)[:, None]
    return x[i] * (1 - f) + x[i + 1] * f


def smooth_boundaries(x: np.ndarray, boundaries, half_width: int) -> np.ndarray:
    """Cubic (Hermite) interpolation across each boundary frame within ``±half_width`` frames.

    ``x (T, D)``; each window ``[b − h, b + h]`` is replaced by the cubic that matches position
    and velocity (one-sided differences) at both window ends — the thesis' figure-to-figure
    transition smoothing.  Returns a new array.
    """
    y = np.array(x, dtype=float, copy=True)
    T = len(y)
    for bnd in boundaries:
        a, e = int(bnd) - half_width, int(bnd) + half_width
        if a < 1 or e > T - 2 or e - a < 2:
            continue
        p0, p1 = y[a], y[e]
        v0 = (y[a] - y[a - 1]) * (e - a)
        v1 = (y[e + 1] - y[e]) * (e - a)
        s = np.linspace(0.0, 1.0, e - a + 1)[:, None]
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        y[a : e + 1] = h00 * p0 + h10 * v0 + h01 * p1 + h11 * v1
    return y
