"""Dance-style classifier (thesis §5.2.1): one MFCC HMM per style, classifying a window of audio.

Each style's left-to-right HMM (diagonal Gaussian mixtures) is trained on ``segment_s``-long
MFCC segments cut from that style's training songs.  A window is cut into such segments and
each style scored by the mean segment log-likelihood; the confidence is the share of segments
whose own best style is the winner.

Extension beyond the thesis (``rhythm_weight > 0``, on by default): when the window's beats are
given, ``rhythm_weight × [log P(meter | style) + log N(log tempo | style)]`` is added, the meter
and tempo statistics being learned from the training songs' beats.  Ballroom styles are defined
by tempo and metre (waltz 3/4 at ~87 BPM, rumba ~65–95, cha-cha ~115–125), which 28 pieces of
MFCCs alone do not separate (about 60 % in cross-validation; see ``bench/learn_eval.py``).
``rhythm_weight = 0`` is the thesis' MFCC-only classifier.

The tempo a beat tracker reports is sometimes an octave off (a slow rumba at 65 BPM tracked at
130, every off-beat taken for a beat).  So the tempo term does not take the tempo as given: it
is ``log Σ_f P(f) N(log(f · BPM) | style)`` over the octave errors ``f`` ∈ {1, ½, 2}, with
``P(½) = P(2) = octave_error`` (:meth:`tempo_logpdf`).  A rumba tracked at double tempo then
still scores as a rumba, only ``log octave_error`` lower, instead of as the cha-cha or tango
its tracked tempo falls on.

Familiarity: the HMMs always name a winner, even for a sine tone or speech, and a steady tone
can even score *well* under them (constant frames sit near a state mean).  So ``fit`` also
models what a training segment looks like as a whole — mean and log standard deviation of
each standardised MFCC column over the segment, a diagonal Gaussian — and keeps the
``familiar_quantile`` quantile of the training segments' log-likelihood as ``floor_``;
:meth:`familiarity` is the share of a window's segments above it, and the confidence of
:meth:`predict` is scaled by it, so that sound unlike any training music gets a low
confidence instead of a confident guess.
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

    familiar_quantile: quantile of the training segments' familiarity log-likelihood kept as
    ``floor_``.

    octave_error: prior probability that the tracked tempo is half, and that it is double,
    the music's (each; 0: the tempo is taken as given).

    Fitted: ``styles_``, ``models_``, ``mean_ (39,)``, ``scale_ (39,)`` (feature standardisation
    from the training songs), ``familiar_ (2, 78)`` (mean and std of the segment statistics)
    and ``floor_`` (``None`` for both in models saved before them).
    """

    fps = 100.0

    def __init__(self, n_states: int = 3, n_mix: int = 4, segment_s: float = 2.0, pool: int = 4,
                 max_segments: int = 15, min_covar: float = 1e-2, n_iter: int = 6,
                 rhythm_weight: float = 1.0, familiar_quantile: float = 0.02,
                 octave_error: float = 0.1, random_state: int = 0):
        if not 0.0 <= octave_error < 0.5:
            raise ValueError("octave_error must be in [0, 0.5)")
        self.rhythm_weight = rhythm_weight
        self.octave_error = octave_error
        self.familiar_quantile = familiar_quantile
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

    def fit(self, mfccs: list[np.ndarray], styles: list[str],
            beats: list[tuple[np.ndarray, np.ndarray]] | None = None) -> StyleClassifier:
        """``mfccs[k] (n, 39)`` at 100 fps with style ``styles[k]``; ``beats[k]`` =
        ``(beat times, beat_in_bar)`` of song ``k`` for the rhythm statistics (optional)."""
        allX = np.concatenate([pool_frames(m, self.pool) for m in mfccs])
        self.mean_ = allX.mean(axis=0)
        sd = allX.std(axis=0)
        self.scale_ = np.where(sd > 1e-8, sd, 1.0)
        self.styles_ = sorted(set(styles))
        self.models_ = []
        for st in self.styles_:
            segs = []
            for m, s in zip(mfccs, styles, strict=False):
                if s == st:
                    segs += self._segments(self._prep(m), self.max_segments)
            model = LeftToRightHMM(self.n_states, emission="gmm", n_mix=self.n_mix, skip=False,
                                   min_covar=self.min_covar, n_iter=self.n_iter,
                                   random_state=self.random_state)
            self.models_.append(model.fit(segs))
        stats = np.concatenate([self._segment_stats(m) for m in mfccs])
        sd = stats.std(axis=0)
        self.familiar_ = np.stack([stats.mean(axis=0), np.where(sd > 1e-6, sd, 1e-6)])
        self.floor_ = float(np.quantile(self._familiar_loglik(stats), self.familiar_quantile))
        # rhythm statistics: P(meter | style) (meters 2..4, add-0.5) and log-tempo Gaussians
        S = len(self.styles_)
        self.meter_logp_ = np.zeros((S, 3))
        self.tempo_ = np.zeros((S, 2))  # mean and std of log(BPM)
        if beats is not None:
            for k, st in enumerate(self.styles_):
                rows = [rhythm_of(*b) for b, s in zip(beats, styles, strict=False) if s == st]
                rows = [r for r in rows if r is not None]
                cnt = np.full(3, 0.5)
                for m, _ in rows:
                    if 2 <= m <= 4:
                        cnt[m - 2] += 1
                self.meter_logp_[k] = np.log(cnt / cnt.sum())
                lt = np.log([bpm for _, bpm in rows]) if rows else np.array([np.log(100.0)])
                self.tempo_[k] = [lt.mean(), max(0.08, lt.std() if len(lt) > 1 else 0.15)]
        else:
            self.tempo_[:, 1] = np.inf
        return self

    def rhythm_scores(self, beats: np.ndarray, beat_in_bar: np.ndarray,
                      octave_error: float | None = None) -> np.ndarray:
        """``log P(meter | style) + log N(log BPM | style)`` per style ``(n_styles,)``, of the
        meter and tempo of a beat sequence (:func:`rhythm_of`; zeros with fewer than 4
        beats; ``octave_error`` as in :meth:`tempo_logpdf`)."""
        r = rhythm_of(beats, beat_in_bar)
        return np.zeros(len(self.styles_)) if r is None else \
            self.tempo_meter_scores(*r, octave_error=octave_error)

    def tempo_meter_scores(self, meter: int, bpm: float, octave_error: float | None = None
                           ) -> np.ndarray:
        """``log P(meter | style) + log N(log BPM | style)`` per style ``(n_styles,)`` of a
        given meter and tempo (BPM): the style prior over tempo and meter (``octave_error`` as
        in :meth:`tempo_logpdf`)."""
        if not np.all(np.isfinite(self.tempo_[:, 1])) or not bpm > 0:
            return np.zeros(len(self.styles_))
        m = int(meter)
        lm = self.meter_logp_[:, m - 2] if 2 <= m <= 4 else np.zeros(len(self.styles_))
        return lm + self.tempo_logpdf(bpm, octave_error=octave_error)

    def tempo_logpdf(self, bpm: float, factor: float | None = None,
                     octave_error: float | None = None) -> np.ndarray:
        """Log-density of a tracked tempo (BPM) under each style's log-tempo Gaussian
        ``(n_styles,)``: of the music's tempo being ``factor · bpm`` when ``factor`` is given,
        else summed over the tracker's octave errors (``factor`` 1, ½, 2 with prior
        ``1 - 2 · e``, ``e``, ``e``; ``e`` = ``octave_error``, by default the fitted
        :attr:`octave_error`; 0 for beats that are annotated, not tracked)."""
        mu, sd = self.tempo_[:, 0], self.tempo_[:, 1]

        def at(f: float) -> np.ndarray:
            z = (np.log(f * bpm) - mu) / sd
            return -0.5 * z * z - np.log(sd) - 0.5 * np.log(2 * np.pi)

        if factor is not None:
            return at(float(factor))
        e = float(getattr(self, "octave_error", 0.0) if octave_error is None else octave_error)
        if e <= 0:
            return at(1.0)
        return np.logaddexp.reduce(np.stack([np.log1p(-2 * e) + at(1.0), np.log(e) + at(0.5),
                                             np.log(e) + at(2.0)]), axis=0)

    def octave(self, style: str, bpm: float) -> float:
        """The most probable factor ``f`` (1, ½ or 2) between a tracked tempo ``bpm`` and the
        tempo ``style`` is danced at, under the style's log-tempo Gaussian and the octave
        errors' prior (:meth:`tempo_logpdf`); 1 without tempo statistics or octave errors."""
        e = float(getattr(self, "octave_error", 0.0))
        if e <= 0 or not bpm > 0 or style not in self.styles_ or \
                not np.all(np.isfinite(self.tempo_[:, 1])):
            return 1.0
        k = self.styles_.index(style)
        fs = (1.0, 0.5, 2.0)
        lp = [np.log1p(-2 * e) if f == 1.0 else np.log(e) for f in fs]
        post = [p + self.tempo_logpdf(bpm, f)[k] for p, f in zip(lp, fs, strict=True)]
        return fs[int(np.argmax(post))]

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

    def _segment_stats(self, mfcc: np.ndarray) -> np.ndarray:
        """Per segment: mean and log std of every standardised column → ``(n_segments, 78)``."""
        X = self._prep(mfcc)
        n = self.seg_frames
        k = max(1, len(X) // n)
        segs = X[: k * n].reshape(k, n, -1) if len(X) >= n else X[None]
        return np.concatenate([segs.mean(axis=1), np.log(segs.std(axis=1) + 1e-3)], axis=1)

    def _familiar_loglik(self, stats: np.ndarray) -> np.ndarray:
        mu, sd = self.familiar_
        return -0.5 * np.mean(((stats - mu) / sd) ** 2, axis=1)

    def familiarity(self, mfcc: np.ndarray) -> float:
        """Share of the window's segments that look like training music (1 for dance music
        like the training songs, near 0 for a steady tone, silence or noise; 1 for a model
        saved before familiarity existed)."""
        if getattr(self, "floor_", None) is None or getattr(self, "familiar_", None) is None:
            return 1.0
        return float(np.mean(self._familiar_loglik(self._segment_stats(mfcc)) >= self.floor_))

    def predict(self, mfcc: np.ndarray, beats: np.ndarray | None = None,
                beat_in_bar: np.ndarray | None = None, rhythm_weight: float | None = None,
                rhythm: tuple[int, float] | None = None, octave_error: float | None = None
                ) -> tuple[str, float, np.ndarray]:
        """Style of a window ``(n, 39)``: ``(style, confidence in [0, 1], scores)``.

        ``beats``/``beat_in_bar`` of the window add the rhythm term (``rhythm_weight``, or the
        fitted one; short windows gain from a larger one: ``livedance.live.engine``);
        ``rhythm``, a ``(meter, BPM)`` known otherwise (the live tracker's), gives it instead
        (:meth:`tempo_meter_scores`); ``octave_error`` overrides the fitted one (0 for annotated
        beats, which have no octave errors).  The
        confidence is the share of segments voting for the winner, times the share that sound
        like training music (:meth:`familiarity`).
        """
        sc = self.segment_scores(mfcc)
        sc = np.where(np.isfinite(sc), sc, -1e12) / self.seg_frames  # nats per frame
        given, rhythm = rhythm, np.zeros(len(self.styles_))
        rw = self.rhythm_weight if rhythm_weight is None else float(rhythm_weight)
        if given is not None and rw > 0:
            rhythm = rw * self.tempo_meter_scores(*given, octave_error=octave_error)
        elif beats is not None and beat_in_bar is not None and rw > 0:
            rhythm = rw * self.rhythm_scores(beats, beat_in_bar, octave_error)
        total = sc.mean(axis=0) + rhythm
        best = int(np.argmax(total))
        votes = np.argmax(sc + rhythm[None, :], axis=1)
        conf = float(np.mean(votes == best))
        conf *= self.familiarity(mfcc)
        return self.styles_[best], conf, total

    def predict_windows(self, mfcc: np.ndarray, window_s: float = 30.0,
                        beats: np.ndarray | None = None, beat_in_bar: np.ndarray | None = None,
                        octave_error: float | None = None) -> list[tuple[float, str, float]]:
        """Classify consecutive windows: ``[(start_s, style, confidence), …]`` (``beats`` in s
        from the start of ``mfcc``, optional; ``octave_error`` as in :meth:`predict`)."""
        w = int(window_s * self.fps)
        out = []
        for a in range(0, max(1, len(mfcc) - w // 2), w):
            seg = mfcc[a:a + w]
            if len(seg) < self.seg_frames * self.pool:
                break
            b = bb = None
            if beats is not None and beat_in_bar is not None:
                m = (beats >= a / self.fps) & (beats < (a + w) / self.fps)
                b, bb = beats[m], np.asarray(beat_in_bar)[m]
            st, conf, _ = self.predict(seg, b, bb, octave_error=octave_error)
            out.append((a / self.fps, st, conf))
        return out


def rhythm_of(beats: np.ndarray, beat_in_bar: np.ndarray) -> tuple[int, float] | None:
    """``(meter, BPM)`` of a beat sequence (median inter-beat interval), or ``None``."""
    beats = np.asarray(beats, dtype=float)
    if len(beats) < 4:
        return None
    ibi = float(np.median(np.diff(beats)))
    if ibi <= 0:
        return None
    return int(np.max(beat_in_bar)), 60.0 / ibi
