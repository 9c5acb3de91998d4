"""Constant-velocity Kalman filters, one per marker (thesis §3.1.2, after [44]).

The state of a marker is its 3D position and velocity.  The filter smooths each frame's
triangulated position and predicts the next frame's, which places the next search windows.
Process noise is white acceleration (discrete model, standard deviation ``accel_std``
m/s² per frame), measurement noise isotropic (``meas_std`` m).  With both isotropic the three
axes share one 2 x 2 covariance (position, velocity), so a bank of M markers is a few
vectorised products per frame.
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
    meas_std : float, m, measurement noise of a triangulated position
    init_vel_std : float, m/s, velocity uncertainty of a (re)started track

    Attributes
    ----------
    x : ndarray, shape (n, 2, 3), position (m) and velocity (m/s) of each marker
    P : ndarray, shape (n, 2, 2), the per-axis covariance (m², m²/s, m²/s²)
    active : ndarray of bool, shape (n,), whether a marker's track has been started
    """

    def __init__(self, n: int, dt: float, accel_std: float = 25.0, meas_std: float = 0.003,
                 init_vel_std: float = 1.0):
        self.n, self.dt = int(n), float(dt)
        self.accel_std, self.meas_std, self.init_vel_std = accel_std, meas_std, init_vel_std
        self.F = np.array([[1.0, dt], [0.0, 1.0]])
        g = np.array([0.5 * dt * dt, dt])
        self.Q = np.outer(g, g) * accel_std ** 2
        self.x = np.zeros((self.n, 2, 3))
        self.P = np.zeros((self.n, 2, 2))
        self.active = np.zeros(self.n, bool)

    def start(self, idx: np.ndarray, pos: np.ndarray) -> None:
        """(Re)start the tracks ``idx`` at positions ``pos`` (k, 3) m, at rest."""
        idx = np.asarray(idx, int)
        self.x[idx, 0] = pos
        self.x[idx, 1] = 0.0
        self.P[idx] = np.diag([self.meas_std ** 2, self.init_vel_std ** 2])
        self.active[idx] = True

    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """Advance every track one frame; returns the predicted positions (n, 3) m and their
        per-axis standard deviations (n,) m."""
        self.x = np.einsum("ij,njk->nik", self.F, self.x)
        self.P = self.F @ self.P @ self.F.T + self.Q
        return self.x[:, 0].copy(), np.sqrt(self.P[:, 0, 0])

    def update(self, idx: np.ndarray, z: np.ndarray) -> None:
        """Correct the tracks ``idx`` with measured positions ``z`` (k, 3) m."""
        idx = np.asarray(idx, int)
        if len(idx) == 0:
            return
        P = self.P[idx]
        S = P[:, 0, 0] + self.meas_std ** 2
        K = P[:, :, 0] / S[:, None]                       # (k, 2)
        innov = z - self.x[idx, 0]                        # (k, 3)
        self.x[idx] += K[:, :, None] * innov[:, None, :]
        self.P[idx] = P - K[:, :, None] * P[:, None, 0, :]

    def gate(self, idx: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Squared Mahalanobis distance (3 dof) of measurements ``z`` (k, 3) from the
        predicted positions of ``idx``."""
        idx = np.asarray(idx, int)
        S = self.P[idx, 0, 0] + self.meas_std ** 2
        return np.sum((z - self.x[idx, 0]) ** 2, axis=1) / S

    @property
    def position(self) -> np.ndarray:
        return self.x[:, 0].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.x[:, 1].copy()
