"""HMM motion generation: MLPG against a dense solve, the thesis sampler, boundary smoothing."""

from __future__ import annotations

import numpy as np

from livedance.motion.generate import (
    DELTA_WINDOWS,
    _normal_equations,
    dynamic_features,
    expected_durations,
    mlpg,
    smooth_boundaries,
    thesis_generate,
)


def _dense_W(T):
    """Stacked dense window matrix (3T, T) with the edge frames repeated."""
    W = [np.eye(T)]
    for w in DELTA_WINDOWS:
        M = np.zeros((T, T))
        for t in range(T):
            for k, off in zip(w, (-1, 0, 1)):
                M[t, min(max(t + off, 0), T - 1)] += k
        W.append(M)
    return np.vstack(W)


def test_dynamic_features_match_dense_windows():
    x = np.random.default_rng(0).standard_normal((9, 2))
    F = dynamic_features(x)
    W = _dense_W(9)
    for d in range(2):
        np.testing.assert_allclose(F[:, d::2].T.ravel(), W @ x[:, d], atol=1e-12)


def test_mlpg_equals_dense_solution():
    rng = np.random.default_rng(1)
    T, D = 25, 3
    means = rng.standard_normal((T, 3, D))
    var = rng.uniform(0.1, 2.0, (T, 3, D))
    var[5:12, 0, 1] = np.inf  # no static constraint there
    y = mlpg(means, var)
    W = _dense_W(T)
    for d in range(D):
        p = 1 / var[:, :, d].T.ravel()
        p[~np.isfinite(var[:, :, d].T.ravel())] = 0
        mu = np.where(p > 0, means[:, :, d].T.ravel(), 0)
        A = W.T @ (p[:, None] * W) + 1e-9 * np.eye(T)
        np.testing.assert_allclose(y[:, d], np.linalg.solve(A, W.T @ (p * mu)), atol=1e-8)


def test_mlpg_recovers_a_trajectory_from_its_own_statistics():
    t = np.linspace(0, 4 * np.pi, 300)
    x = np.stack([np.sin(t), np.cos(2 * t), t / 10], axis=1)
    F = dynamic_features(x).reshape(300, 3, 3)
    var = np.full(F.shape, 1e-4)
    np.testing.assert_allclose(mlpg(F, var), x, atol=1e-8)
    var[:, 0] = np.inf  # Δ/Δ² only, anchored at the first frame: integration recovers x
    var[0, 0] = 1e-8
    np.testing.assert_allclose(mlpg(F, var), x, atol=1e-5)


def test_mlpg_variation_samples_the_trajectory_posterior():
    rng = np.random.default_rng(2)
    T = 12
    means = rng.standard_normal((T, 3, 1))
    var = rng.uniform(0.2, 1.0, (T, 3, 1))
    draws = np.array([mlpg(means, var, variation=1.0, rng=np.random.default_rng(s))[:, 0]
                      for s in range(3000)])
    W = _dense_W(T)
    p = 1 / var[:, :, 0].T.ravel()
    cov = np.linalg.inv(W.T @ (p[:, None] * W))
    emp = np.cov(draws.T)
    assert np.abs(emp - cov).max() < 0.1 * np.abs(cov).max()
    ml = mlpg(means, var)
    np.testing.assert_allclose(draws.mean(0), ml[:, 0], atol=4 * np.sqrt(cov.diagonal().max()
                                                                          / 3000) + 1e-3)
    a = mlpg(means, var, variation=0.5, rng=np.random.default_rng(7))
    b = mlpg(means, var, variation=0.5, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)  # seeded
    assert not np.allclose(a, ml)


def test_normal_equations_banded_form():
    rng = np.random.default_rng(3)
    T = 7
    means, prec = rng.standard_normal((T, 3, 1)), rng.uniform(0.5, 2, (T, 3, 1))
    ab, b = _normal_equations(means, prec)
    W = _dense_W(T)
    p = prec[:, :, 0].T.ravel()
    A = W.T @ (p[:, None] * W)
    for off in range(3):
        np.testing.assert_allclose(ab[2 - off, off:, 0], np.diag(A, off), atol=1e-12)
    np.testing.assert_allclose(b[:, 0], W.T @ (p * means[:, :, 0].T.ravel()), atol=1e-12)


def test_expected_durations():
    A = np.diag([0.5, 0.9, 0.75, 1.0])
    d = expected_durations(A, 100)
    assert d.sum() == 100 and (d >= 1).all()
    assert d[1] > d[2] > d[0]  # σ = 2, 10, 4, and the absorbing state capped
    assert expected_durations(A, 2).sum() == 2


def test_thesis_generate_shape_seed_and_ends():
    rng = np.random.default_rng(4)
    D, P, L = 4, 3, 40
    traj = np.cumsum(rng.standard_normal((50, D)) * 0.1, axis=0)
    mu = np.zeros((P, 2 * D))
    cov = np.tile(np.eye(2 * D) * 1e-3, (P, 1, 1))
    A = np.diag([0.8, 0.8, 1.0])
    y0 = thesis_generate(mu, cov, A, L, traj, variation=0.0, rng=np.random.default_rng(0))
    y1 = thesis_generate(mu, cov, A, L, traj, variation=1.0, rng=np.random.default_rng(0))
    y2 = thesis_generate(mu, cov, A, L, traj, variation=1.0, rng=np.random.default_rng(0))
    assert y0.shape == (L, D)
    np.testing.assert_array_equal(y1, y2)
    assert not np.allclose(y0, y1)
    # ends stay on the mean trajectory, so consecutive figures still join
    np.testing.assert_allclose(y1[[0, -1]], traj[[0, -1]], atol=1e-9)


def test_smooth_boundaries_removes_a_jump_locally():
    x = np.concatenate([np.zeros((50, 1)), np.ones((50, 1))])
    y = smooth_boundaries(x, [50], half_width=6)
    assert np.abs(np.diff(y[:, 0])).max() < 0.3
    np.testing.assert_array_equal(y[:43], x[:43])
    np.testing.assert_array_equal(y[57:], x[57:])
