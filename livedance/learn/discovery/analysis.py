"""The whole analysis of one style's pieces (thesis ch. 4): per stream a model with M chosen
by the fitness measures, its patterns against the expert's figures, and the co-occurrence of
every pair of streams."""

from __future__ import annotations

import numpy as np

from livedance.learn.discovery.selection import select_branches
from livedance.learn.discovery.statistics import (
    cooccurrence,
    label_agreement,
    row_percentages,
    shift_test,
)
from livedance.learn.discovery.streams import PieceStreams

__all__ = ["PAIRS", "STREAMS", "analyse"]


#: What each stream models: (description, states per branch N, principal components).
STREAMS = {
    "motion": ("whole-body joint displacements", 8, 12),
    "music": ("MFCC", 5, None),
    "left_arm": ("left arm joint displacements", 8, 6),
    "right_arm": ("right arm joint displacements", 8, 6),
    "left_leg": ("left leg joint displacements", 8, 6),
    "right_leg": ("right leg joint displacements", 8, 6),
}

#: Stream pairs whose co-occurrence is tabulated (thesis Tables 4.1–4.6).
PAIRS = (("music", "motion"), ("right_arm", "left_arm"), ("right_leg", "left_leg"),
         ("left_arm", "left_leg"), ("right_arm", "right_leg"), ("right_arm", "music"))


def _stream(p: PieceStreams, name: str) -> np.ndarray:
    return p.music if name == "music" else p.motion if name == "motion" else p.parts[name]


def analyse(pieces: list[PieceStreams], streams=("motion", "music"), candidates=range(2, 9),
            n_shifts: int = 200, seed: int = 0, progress=None) -> dict:
    """Thesis ch. 4 on the pieces of one style: for every stream a :class:`ParallelHMM`
    with M chosen by :func:`select_branches`, its segmentation of every piece, the agreement
    of its patterns with the expert's figures (against chance), and the co-occurrence of every
    pair of :data:`PAIRS` among ``streams`` with its shift test.  ``progress(stream, M)``.
    Returns a JSON-ready dict (models under ``"_models"``)."""
    fps = pieces[0].fps
    res: dict = {"pieces": [p.id for p in pieces], "fps": fps,
                 "frames": int(sum(len(p.times) for p in pieces)), "streams": {}, "pairs": [],
                 "_models": {}}
    labels = {}
    for name in streams:
        desc, N, k = STREAMS[name]
        X = [_stream(p, name) for p in pieces]
        sel = select_branches(X, candidates, n_states=N, n_components=k, random_state=seed,
                              progress=(lambda M, n=name: progress(n, M)) if progress else None)
        h = sel.model
        segs = h.segment_many(X)
        labels[name] = [s.labels for s in segs]
        agree = label_agreement(labels[name], [p.figures for p in pieces],
                                [s.segments for s in segs], seed=seed)
        lens = np.concatenate([s.segments[:, 1] - s.segments[:, 0] for s in segs]) / fps
        res["streams"][name] = {
            "what": desc, "n_states": N, "n_components": k, "n_features": int(X[0].shape[1]),
            "candidates": sel.candidates.tolist(), "alpha": sel.alpha.round(4).tolist(),
            "beta": sel.beta.round(4).tolist(), "branches": sel.best,
            "segments": int(len(lens)), "mean_segment_s": round(float(lens.mean()), 3),
            "figures": {k2: (round(v, 4) if isinstance(v, float) else v)
                        for k2, v in agree.items()},
            "per_piece": {p.id: [[round(float(p.times[0] + a / fps), 2),
                                  round(float(p.times[0] + b / fps), 2), int(m)]
                                 for a, b, m in s.segments] for p, s in zip(pieces, segs,
                                                                            strict=True)},
        }
        res["_models"][name] = h
    for a, b in PAIRS:
        if a not in labels or b not in labels:
            continue
        na, nb = res["streams"][a]["branches"], res["streams"][b]["branches"]
        C = cooccurrence(labels[a], labels[b], na, nb)
        test = shift_test(labels[a], labels[b], n_shifts=n_shifts, min_shift=int(2 * fps),
                          seed=seed)
        res["pairs"].append({"rows": a, "cols": b, "counts": C.tolist(),
                             "row_percent": row_percentages(C).round(2).tolist(),
                             **{k: round(v, 5) for k, v in test.items()}})
    return res
