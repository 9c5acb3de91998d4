"""The streams of a danced piece (thesis §4.3): music and motion on one frame grid.

The expert's choreography of a piece is danced with its own capture takes (each take
time-warped onto the piece's beats), giving the whole body's joint displacements
(§3.2.1), those of each arm and leg, and the figure label of every frame; the piece's MFCC
frames are averaged onto the same grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from livedance.audio.features import MFCC
from livedance.data.corpus import beat_time
from livedance.learn.features import SR, song_features
from livedance.motion.features import displacement_features

__all__ = ["BODY_PARTS", "PieceStreams", "corpus_pieces", "piece_streams"]


#: Joints of the body-part streams (the thesis' second case: arms and legs separately).
BODY_PARTS = {
    "left_arm": ("LeftArm", "LeftForeArm", "LeftHand", "LeftHandEnd"),
    "right_arm": ("RightArm", "RightForeArm", "RightHand", "RightHandEnd"),
    "left_leg": ("LeftLeg", "LeftFoot", "LeftToe"),
    "right_leg": ("RightLeg", "RightFoot", "RightToe"),
}


@dataclass
class PieceStreams:
    """A danced piece on one frame grid: ``times (T,)`` s, ``music (T, 39)`` MFCC means per
    frame, ``motion (T, 9J)`` joint displacements ``[f, Δf, Δ²f]`` (§3.2.1) of the whole body,
    ``parts`` the same for each :data:`BODY_PARTS` entry, ``figures (T,)`` the expert's figure
    label of every frame (``HOLD`` included)."""

    id: str
    style: str
    fps: float
    times: np.ndarray
    music: np.ndarray
    motion: np.ndarray
    parts: dict
    figures: np.ndarray


def _take_positions(corpus, take, cache: dict) -> np.ndarray:
    """Joint world positions ``(n, J, 3)`` of a capture take on the canonical skeleton."""
    if take.take not in cache:
        sk = corpus.skeleton
        a = take.angles
        src = corpus.subjects.get(take.subject) if take.subject is not None else None
        if src is not None:
            a = sk.retarget(a, src)
        cache[take.take] = sk.fk(a)
    return cache[take.take]


def piece_streams(corpus, perf, mfcc: np.ndarray, mfcc_fps: float, fps: float = 25.0,
                  cache: dict | None = None) -> PieceStreams | None:
    """The expert's choreography of ``perf`` danced with its own capture takes (each take
    time-warped onto the piece's beats), and the piece's MFCC frames ``(n, 39)`` at
    ``mfcc_fps``, on a common grid of ``fps`` frames per second over the danced span.

    A figure that names no take is danced with its label's first take; one without any
    capture (``HOLD``) holds the pose it starts from.  Returns ``None``
    when a figure's take is not in ``corpus`` (e.g. the waltz, which has no capture).
    """
    cache = {} if cache is None else cache
    figs = perf.figures
    if not figs:
        return None
    takes = []
    for f in figs:
        if f.take is None:  # HOLD, or a corpus that does not name takes: the label's first
            first = corpus.takes.get(f.label) or [None]
            takes.append(first[0])
            continue
        try:
            takes.append(corpus.find_take(f.take))
        except KeyError:
            return None
    t0 = beat_time(perf.beats, figs[0].start_beat)
    t1 = beat_time(perf.beats, figs[-1].end_beat)
    times = t0 + np.arange(int(np.floor((t1 - t0) * fps))) / fps
    if len(times) < 2:
        return None
    # fractional beat index of every frame (beats extrapolated at the edge periods)
    nb = max(figs[-1].end_beat + 1, len(perf.beats))
    grid = np.array([beat_time(perf.beats, i) for i in range(nb)])
    b = np.interp(times, grid, np.arange(nb, dtype=float))
    starts = np.array([f.start_beat for f in figs])
    k = np.clip(np.searchsorted(starts, b, side="right") - 1, 0, len(figs) - 1)
    J = len(corpus.skeleton.names)
    pos = np.full((len(times), J, 3), np.nan)
    for i, (f, tk) in enumerate(zip(figs, takes, strict=True)):
        on = np.flatnonzero(k == i)
        if tk is None or len(on) == 0:
            continue
        P = _take_positions(corpus, tk, cache)
        u = np.clip((b[on] - f.start_beat) / f.n_beats, 0.0, 1.0) * (len(P) - 1)
        lo = np.floor(u).astype(int)
        hi = np.minimum(lo + 1, len(P) - 1)
        w = (u - lo)[:, None, None]
        pos[on] = (1 - w) * P[lo] + w * P[hi]
    have = np.flatnonzero(~np.isnan(pos[:, 0, 0]))
    if len(have) == 0:
        return None
    # HOLD: the last pose before (or the first after, at the start)
    fill = have[np.clip(np.searchsorted(have, np.arange(len(times)), side="right") - 1,
                        0, len(have) - 1)]
    fill = np.where(np.arange(len(times)) < have[0], have[0], fill)
    pos = pos[fill]
    names = list(corpus.skeleton.names)
    motion = displacement_features(pos, names)
    parts = {}
    for name, joints in BODY_PARTS.items():
        idx = [names.index(j) for j in joints if j in names]
        cols = np.concatenate([np.arange(3 * i, 3 * i + 3) + o for o in (0, 3 * J, 6 * J)
                               for i in idx])
        parts[name] = motion[:, np.sort(cols)]
    # MFCC means over every output frame's span
    n = len(mfcc)
    e0 = np.clip(np.round(times * mfcc_fps).astype(int), 0, n - 1)
    e1 = np.clip(np.round((times + 1.0 / fps) * mfcc_fps).astype(int), e0 + 1, n)
    cs = np.concatenate([np.zeros((1, mfcc.shape[1])), np.cumsum(mfcc, axis=0)])
    music = (cs[e1] - cs[e0]) / (e1 - e0)[:, None]
    labels = np.array([figs[i].label for i in k])
    return PieceStreams(perf.id, perf.style, fps, times, music, motion, parts, labels)


def corpus_pieces(corpus, styles=None, fps: float = 25.0, progress=None
                  ) -> dict[str, list[PieceStreams]]:
    """:func:`piece_streams` of every danced piece of a loaded corpus with music and capture,
    grouped by style (``styles``: only those).  ``progress()`` is called per piece."""
    mfcc_fps = MFCC(SR).fps
    cache: dict = {}
    out: dict[str, list[PieceStreams]] = {}
    for p in corpus.performances:
        if p.audio is None or not p.figures or (styles and p.style not in styles):
            continue
        mf = song_features(p.audio, ("mfcc",), SR)["mfcc"]
        ps = piece_streams(corpus, p, mf, mfcc_fps, fps, cache)
        if ps is not None:
            out.setdefault(p.style, []).append(ps)
        if progress:
            progress()
    return out
