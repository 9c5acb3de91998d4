"""Synthetic performances whose music depends on the figures, to show that the models learn.

Each style has a few figures with fixed lengths and a preferred successor (a noisy cycle);
each figure has its own chroma template per beat, and each style its own MFCC mean, both with
Gaussian noise.  A correct learner recovers the figures from the music and the style from the
MFCCs; a broken one does not.  Used by the tests and by ``bench/``.
"""

from __future__ import annotations

import numpy as np

from livedance.data.corpus import FigureSpan, Performance
from livedance.learn.features import FEATURE_FPS, model_fps
from livedance.learn.model import DEFAULT_CONFIG, SongData

STYLE_METER = {"C": 4, "W": 3}


def synthetic_songs(n_songs: int = 6, styles: tuple[str, ...] = ("C", "W"), n_figures: int = 4,
                    figures_per_song: int = 16, noise: float = 0.6, bpm: float = 120.0,
                    fps: float | None = None, follow: float = 0.8, seed: int = 0) -> list[SongData]:
    """``n_songs`` songs per style as :class:`SongData` (``X`` and ``mfcc`` synthetic).

    Figure ``k`` of a style lasts ``meter × (1 + k % 2)`` beats and is followed by figure
    ``k+1`` with probability ``follow`` (else a random one).  ``X`` has 36 columns at ``fps``
    (default the model rate of the default ``pool``, 19.955); ``mfcc`` 39 columns at 99.77 fps.
    """
    if fps is None:
        fps = model_fps(DEFAULT_CONFIG["pool"])
    rng = np.random.default_rng(seed)
    tmpl_rng = np.random.default_rng(1234)  # templates are the same whatever the seed
    songs = []
    for st in styles:
        meter = STYLE_METER.get(st, 4)
        templates = {k: tmpl_rng.normal(0, 1.5, (4 * meter, 36)) for k in range(n_figures)}
        style_mean = tmpl_rng.normal(0, 2.0, 39)
        for s in range(n_songs):
            k = int(rng.integers(n_figures))
            figs, beat = [], 0
            for _ in range(figures_per_song):
                n_beats = meter * (1 + k % 2)
                figs.append(FigureSpan(f"{st}-{k + 1}", beat, n_beats))
                beat += n_beats
                k = (k + 1) % n_figures if rng.random() < follow else int(rng.integers(n_figures))
            n_beats_total = beat + meter
            ibi = 60.0 / bpm * (1 + 0.02 * rng.standard_normal())
            beats = 0.5 + ibi * np.arange(n_beats_total)
            beat_in_bar = (np.arange(n_beats_total) % meter) + 1
            T = int(np.ceil((beats[-1] + ibi + 0.5) * fps))
            X = noise * rng.standard_normal((T, 36))
            for f in figs:
                k = int(f.label.split("-")[1]) - 1
                a = int(round(beats[f.start_beat] * fps))
                b = int(round((beats[f.start_beat] + f.n_beats * ibi) * fps))
                pos = np.minimum(((np.arange(a, b) - a) / (b - a) * f.n_beats).astype(int),
                                 len(templates[k]) - 1)
                X[a:b] += templates[k][pos]
            n_mfcc = int(T * FEATURE_FPS / fps)
            mfcc = style_mean + rng.standard_normal((n_mfcc, 39))
            perf = Performance(f"{st}{s}", st, None, beats, beat_in_bar, figs, meter=meter)
            songs.append(SongData(perf, X, mfcc.astype(np.float32), fps))
    return songs
