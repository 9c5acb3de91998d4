"""The measure features of a live stream: CSCC pooled to the model rate, standardised causally.

Offline, a song's CSCC frames are pooled to the model rate and z-scored with the whole song's
mean and spread (:func:`livedance.learn.model.song_matrix`).  Live, the song is not known yet:
each pooled frame is z-scored with the running mean and spread of everything heard up to and
including it, so a frame never changes once made.
"""

from __future__ import annotations

import numpy as np

from livedance.history import History
from livedance.stream import Stage

__all__ = ["CausalStandardiser"]


class CausalStandardiser(Stage):
    """CSCC frames in, pooled and causally standardised measure frames out.

    Parameters
    ----------
    pool : int
        CSCC frames averaged per model frame (the model's ``config["pool"]``).
    n_features : int
        Values per frame (36 for CSCC).
    keep : int
        Measure frames kept at least (60 s at 19.955 fps: a new dance reads the last seconds).

    :meth:`process_online` takes CSCC frames ``(k, n_features)`` at 99.77 fps
    (:data:`~livedance.learn.features.FEATURE_FPS`) and returns the new measure frames
    ``(m, n_features)`` at the model rate, ``99.77 / pool`` fps
    (:func:`~livedance.learn.features.model_fps`, the rate the model reads them at);
    :attr:`frames` keeps the last ``keep`` of them (indexed from the stream's first).
    """

    def __init__(self, pool: int, n_features: int = 36, keep: int = 1200):
        self.pool, self.n_features, self.keep = int(pool), int(n_features), int(keep)
        self.reset()

    def reset(self) -> None:
        d = self.n_features
        self._rest = np.zeros((0, d))  # CSCC frames not yet pooled
        self.frames = History((d,), dtype=np.float64, capacity=1024, keep=self.keep)
        self._sum = np.zeros(d)
        self._sq = np.zeros(d)
        self._n = 0

    @property
    def X(self) -> np.ndarray:
        """Measure frames so far ``(n, n_features)`` at the model rate (a view)."""
        return self.frames.view()

    def process_online(self, frames: np.ndarray) -> np.ndarray:
        """Pool CSCC ``frames`` and standardise them causally; returns the new measure frames."""
        d = self.n_features
        if len(frames) == 0:
            return np.zeros((0, d))
        buf = np.concatenate([self._rest, frames.astype(np.float64)])
        k = len(buf) // self.pool
        self._rest = buf[k * self.pool:]
        if k == 0:
            return np.zeros((0, d))
        P = buf[: k * self.pool].reshape(k, self.pool, -1).mean(axis=1)
        cs = self._sum + np.cumsum(P, axis=0)
        cq = self._sq + np.cumsum(P * P, axis=0)
        n = self._n + np.arange(1, k + 1)[:, None]
        mu = cs / n
        sd = np.sqrt(np.maximum(cq / n - mu * mu, 0.0))
        self._sum, self._sq, self._n = cs[-1], cq[-1], self._n + k
        Z = (P - mu) / np.where(sd > 1e-6, sd, 1.0)
        self.frames.extend(Z)
        return Z
