"""Constant-velocity Kalman filters, one per marker (thesis §3.1.2, after [44]).

The state of a marker is its 3D position and velocity.  The filter smooths each frame's
triangulated position and predicts the next frame's, which places the next search windows.
Process noise is white acceleration (discrete model, standard deviation ``accel_std`` m/s²),
the noise of a triangulated position isotropic (``meas_std`` m).  The bank is vectorised over
the M markers.
"""

from __future__ import annotations

import numpy as np


class KalmanBank:
    """M independent constant-velocity filters in 3D.

    Parameters
    ----------
    n : int, number of markers
    dt : float, frame interval, s
    accel_std : float, m/s², process noise (white acceleration)
    meas_std : float, m, noise of a triangulated position
    init_vel_std : float, m/s, velocity uncertainty of a (re)started track

    Attributes
    ----------
    x : ndarray, shape (n, 6), position (m) and velocity (m/s) of each marker
    P : ndarray, shape (n, 6, 6), their covariances
    active : ndarray of bool, shape (n,), whether a marker's track has been started
    """

    def __init__(self, n: int, dt: float, accel_std: float = 25.0, meas_std: float = 0.003,
                 init_vel_std: float = 1.0):
        self.n, self.dt = int(n), float(dt)
        self.accel_std, self.meas_std, self.init_vel_std = accel_std, meas_std, init_vel_std
        I3 = np.eye(3)
        self.F = np.block([[I3, dt * I3], [np.zeros((3, 3)), I3]])
        g = np.array([0.5 * dt * dt, dt])
        self.Q = np.kron(np.outer(g, g), I3) * accel_std ** 2
        self.x = np.zeros((self.n, 6))
        self.P = np.zeros((self.n, 6, 6))
        self.active = np.zeros(self.n, bool)

    def start(self, idx, pos: np.ndarray) -> None:
        """(Re)start the tracks ``idx`` at positions ``pos`` (k, 3) m, at rest."""
        idx = np.asarray(idx, int)
        self.x[idx, :3] = pos
        self.x[idx, 3:] = 0.0
        self.P[idx] = np.diag([self.meas_std ** 2] * 3 + [self.init_vel_std ** 2] * 3)
        self.active[idx] = True

    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """Advance every track one frame; returns the predicted positions (n, 3) m and their
        RMS per-axis standard deviations (n,) m."""
        self.x = self.x @ self.F.T
        self.P = self.F @ self.P @ self.F.T + self.Q
        return self.position, self.position_std

    @property
    def position_std(self) -> np.ndarray:
        """RMS per-axis position standard deviation of each track, (n,) m."""
        return np.sqrt(np.trace(self.P[:, :3, :3], axis1=1, axis2=2) / 3.0)

    def update(self, idx, z: np.ndarray, std: np.ndarray | None = None) -> None:
        """Correct the tracks ``idx`` with measured positions ``z`` (k, 3) m, of standard
        deviation ``std`` (k,) m (default ``meas_std``)."""
        idx = np.asarray(idx, int)
        if len(idx) == 0:
            return
        P = self.P[idx]
        r = np.full(len(idx), self.meas_std) if std is None else np.asarray(std, float)
        S = P[:, :3, :3] + np.eye(3) * (r ** 2)[:, None, None]
        K = np.linalg.solve(S, P[:, :3, :]).transpose(0, 2, 1)        # (k, 6, 3)
        self.x[idx] += np.einsum("kij,kj->ki", K, z - self.x[idx, :3])
        self.P[idx] = P - K @ P[:, :3, :]

    def gate(self, idx, z: np.ndarray) -> np.ndarray:
        """Squared Mahalanobis distance (3 dof) of measured positions ``z`` (k, 3) from the
        predicted positions of ``idx``."""
        idx = np.asarray(idx, int)
        S = self.P[idx, :3, :3] + np.eye(3) * self.meas_std ** 2
        e = z - self.x[idx, :3]
        return np.einsum("ki,ki->k", e, np.linalg.solve(S, e[..., None])[..., 0])

    def damp(self, mask: np.ndarray, factor: float) -> None:
        """Scale the velocity of the tracks ``mask`` by ``factor`` (and its covariance
        terms accordingly)."""
        if not np.any(mask):
            return
        D = np.diag([1.0] * 3 + [factor] * 3)
        self.x[mask, 3:] *= factor
        self.P[mask] = D @ self.P[mask] @ D

    def freeze(self, mask: np.ndarray) -> None:
        """Stop the tracks ``mask`` where they are (zero velocity; the covariance keeps
        growing, so their search windows widen)."""
        self.x[mask, 3:] = 0.0

    @property
    def position(self) -> np.ndarray:
        """Positions (n, 3) m (a copy)."""
        return self.x[:, :3].copy()

    @property
    def velocity(self) -> np.ndarray:
        """Velocities (n, 3) m/s (a copy)."""
        return self.x[:, 3:].copy()
