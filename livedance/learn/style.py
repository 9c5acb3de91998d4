"""Dance-style classifier (thesis §5.2.1): one MFCC HMM per style, classifying a window of audio.

Each style's left-to-right HMM (diagonal Gaussian mixtures) is trained on ``segment_s``-long
MFCC segments cut from that style's training songs.  A window is cut into such segments; the
style with the largest summed log-likelihood wins, and the confidence is the share of segments
whose own best style is the winner.
"""

from __future__ import annotations

import numpy as np

from livedance.learn.features import pool_frames
from livedance.learn.hmm import LeftToRightHMM, span_logliks, stack_models, stacked_frame_loglik


class StyleClassifier:
    """Per-style MFCC HMMs.

    Parameters
    ----------
    n_states, n_mix: HMM size per style.
    segment_s: length of the segments the HMMs model (s).
    pool: MFCC frames averaged per model frame (100 fps / pool).
    max_segments: training segments drawn per song (evenly spaced).

    Fitted: ``styles_``, ``models_``, ``mean_ (39,)``, ``scale_ (39,)`` (feature standardisation
    from the training songs).
    """

    fps = 100.0

    def __init__(self, n_states: int = 3, n_mix: int = 4, segment_s: float = 2.0, pool: int = 4,
                 max_segments: int = 40, min_covar: float = 1e-2, n_iter: int = 6,
                 random_state: int = 0):
        self.n_states = n_states
        self.n_mix = n_mix
        self.segment_s = segment_s
        self.pool = pool
        self.max_segments = max_segments
        self.min_covar = min_covar
        self.n_iter = n_iter
        self.random_state = random_state

    @property
    def seg_frames(self) -> int:
        return max(2, int(round(self.segment_s * self.fps / self.pool)))

    def _prep(self, mfcc: np.ndarray) -> np.ndarray:
        return (pool_frames(mfcc, self.pool) - self.mean_) / self.scale_

    def _segments(self, X: np.ndarray, limit: int | None) -> list[np.ndarray]:
        n = self.seg_frames
        k = len(X) // n
        if k == 0:
            return [X] if len(X) >= 2 else []
        idx = np.arange(k)
        if limit is not None and k > limit:
            idx = np.linspace(0, k - 1, limit).round().astype(int)
        return [X[i * n:(i + 1) * n] for i in idx]

    def fit(self, mfccs: list[np.ndarray], styles: list[str]) -> StyleClassifier:
        """``mfccs[k] (n, 39)`` at 100 fps with style ``styles[k]``."""
        allX = np.concatenate([pool_frames(m, self.pool) for m in mfccs])
        self.mean_ = allX.mean(axis=0)
        sd = allX.std(axis=0)
        self.scale_ = np.where(sd > 1e-8, sd, 1.0)
        self.styles_ = sorted(set(styles))
        self.models_ = []
        for st in self.styles_:
            segs = []
            for m, s in zip(mfccs, styles):
                if s == st:
                    segs += self._segments(self._prep(m), self.max_segments)
            model = LeftToRightHMM(self.n_states, emission="gmm", n_mix=self.n_mix, skip=False,
                                   min_covar=self.min_covar, n_iter=self.n_iter,
                                   random_state=self.random_state)
            self.models_.append(model.fit(segs))
        return self

    def segment_scores(self, mfcc: np.ndarray) -> np.ndarray:
        """log-likelihood of every segment under every style → ``(n_segments, n_styles)``."""
        X = self._prep(mfcc)
        n = self.seg_frames
        k = max(1, len(X) // n)
        logA, logpi, last = stack_models(self.models_)
        logB = stacked_frame_loglik(self.models_, X)
        starts = np.arange(k) * n
        length = min(n, len(X))
        sp = span_logliks(logB, logA, logpi, last, starts, length)[:, :, length - 1]
        # score over all final states would need the full alpha; the traversed-model score is
        # what the left-to-right models were trained to explain
        return sp

    def predict(self, mfcc: np.ndarray) -> tuple[str, float, np.ndarray]:
        """Style of a window ``(n, 39)``: ``(style, confidence in [0, 1], summed scores)``."""
        sc = self.segment_scores(mfcc)
        sc = np.where(np.isfinite(sc), sc, -1e12)
        total = sc.sum(axis=0)
        best = int(np.argmax(total))
        votes = np.argmax(sc, axis=1)
        conf = float(np.mean(votes == best))
        return self.styles_[best], conf, total

    def predict_windows(self, mfcc: np.ndarray, window_s: float = 30.0
                        ) -> list[tuple[float, str, float]]:
        """Classify consecutive windows: ``[(start_s, style, confidence), …]``."""
        w = int(window_s * self.fps)
        out = []
        for a in range(0, max(1, len(mfcc) - w // 2), w):
            seg = mfcc[a:a + w]
            if len(seg) < self.seg_frames * self.pool:
                break
            st, conf, _ = self.predict(seg)
            out.append((a / self.fps, st, conf))
        return out
