"""Musical-measure models H^m (thesis §6.2.2): one left-to-right HMM per dance figure.

Each figure's HMM is trained on the chroma (CSCC) frames of the music that accompanied every
occurrence of the figure in the training performances; skips to ``i+2`` absorb differences in
measure durations and diagonal Gaussian mixtures capture the several melodies one figure is
danced to.  Scores are the acoustic term ``b_t(j) = log P(F^m | h^m_j)`` of the decoder.
"""

from __future__ import annotations

import numpy as np

from livedance.learn.hmm import (
    LeftToRightHMM,
    span_logliks,
    stack_models,
    stacked_frame_loglik,
)


class MeasureModels:
    """H^m: ``label → LeftToRightHMM`` on pooled, per-song standardised CSCC frames.

    Parameters
    ----------
    states_per_beat: states per beat of the figure's median length, clipped to
        ``[min_states, max_states]``.
    n_mix: Gaussians per state (diagonal covariance).
    min_covar, n_iter: see :class:`~livedance.learn.hmm.LeftToRightHMM`.

    Fitted: ``labels_`` (list), ``models_`` (list of HMMs, same order).
    """

    def __init__(self, states_per_beat: float = 0.5, min_states: int = 2, max_states: int = 6,
                 n_mix: int = 2, min_covar: float = 1e-2, n_iter: int = 6, random_state: int = 0):
        self.states_per_beat = states_per_beat
        self.min_states = min_states
        self.max_states = max_states
        self.n_mix = n_mix
        self.min_covar = min_covar
        self.n_iter = n_iter
        self.random_state = random_state

    def n_states_for(self, n_beats: float) -> int:
        return int(np.clip(round(self.states_per_beat * n_beats), self.min_states,
                           self.max_states))

    def fit(self, examples: dict[str, list[np.ndarray]], beats: dict[str, list[int]]
            ) -> MeasureModels:
        """``examples[label]``: frame arrays ``(n, d)``; ``beats[label]``: lengths in beats."""
        self.labels_, self.models_ = [], []
        for label in sorted(examples):
            seqs = [X for X in examples[label] if len(X) >= 2]
            if not seqs:
                continue
            n = self.n_states_for(float(np.median(beats[label])))
            n = max(1, min(n, min(len(X) for X in seqs)))
            m = LeftToRightHMM(n_states=n, emission="gmm", n_mix=self.n_mix, skip=True,
                               min_covar=self.min_covar, n_iter=self.n_iter,
                               random_state=self.random_state)
            self.labels_.append(label)
            self.models_.append(m.fit(seqs))
        return self

    def index(self, labels: list[str]) -> list[int]:
        pos = {lab: i for i, lab in enumerate(self.labels_)}
        return [pos[lab] for lab in labels]

    def span_scores(self, X: np.ndarray, labels: list[str], starts: np.ndarray, max_len: int,
                    any_state: bool = False):
        """log P(frames ``s..s+k``, model traversed) → ``(S, len(labels), max_len)``; with
        ``any_state`` also the prefix scores (any final state), see
        :func:`~livedance.learn.hmm.span_logliks`."""
        models = [self.models_[i] for i in self.index(labels)]
        logA, logpi, last = stack_models(models)
        logB = stacked_frame_loglik(models, X)
        return span_logliks(logB, logA, logpi, last, starts, max_len, any_state)

    def segment_score(self, X: np.ndarray, label: str) -> float:
        """log P(X, ends in last state) under one figure's model (for checks and tests)."""
        return self.models_[self.index([label])[0]].score_end(X)
