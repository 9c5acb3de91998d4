"""The correlation analysis of two label streams (thesis §4.2), and the measures a reader needs
to judge it.

The co-occurrence matrix of two label streams on a common frame grid (:func:`cooccurrence`:
row percentages as in Tables 4.1–4.6), with two measures the thesis does not give: the mutual
information between the streams and its distribution when one stream is circularly shifted
against the other (:func:`shift_test`: the co-occurrence chance would give), and the agreement
of a discovered labelling with known labels (:func:`label_agreement`: NMI and purity against,
e.g., the expert's figure labels).
"""

from __future__ import annotations

import numpy as np
from sklearn.metrics import normalized_mutual_info_score

__all__ = ["cooccurrence", "label_agreement", "mutual_information", "row_percentages",
           "shift_test"]


def cooccurrence(a, b, n_a: int | None = None, n_b: int | None = None) -> np.ndarray:
    """Frame counts ``(n_a, n_b)`` of label ``i`` in stream ``a`` together with ``j`` in ``b``
    (label arrays of equal length, or lists of them, one per piece)."""
    a = np.concatenate([np.asarray(x, int) for x in a]) if isinstance(a, list) else np.asarray(a)
    b = np.concatenate([np.asarray(x, int) for x in b]) if isinstance(b, list) else np.asarray(b)
    if a.shape != b.shape:
        raise ValueError(f"label streams differ in length: {a.shape} vs {b.shape}")
    n_a = int(a.max()) + 1 if n_a is None else n_a
    n_b = int(b.max()) + 1 if n_b is None else n_b
    C = np.zeros((n_a, n_b), dtype=np.int64)
    np.add.at(C, (a, b), 1)
    return C


def row_percentages(C: np.ndarray) -> np.ndarray:
    """Each row of a co-occurrence matrix as percentages (Tables 4.1–4.6)."""
    C = np.asarray(C, float)
    s = C.sum(axis=1, keepdims=True)
    return 100.0 * np.divide(C, s, out=np.zeros_like(C), where=s > 0)


def mutual_information(C: np.ndarray) -> float:
    """Mutual information (bits) of the joint distribution given by counts ``C``."""
    C = np.asarray(C, float)
    n = C.sum()
    if n <= 0:
        return 0.0
    P = C / n
    pa, pb = P.sum(axis=1, keepdims=True), P.sum(axis=0, keepdims=True)
    nz = P > 0
    return float((P[nz] * np.log2(P[nz] / (pa @ pb)[nz])).sum())


def _agreement(fi: np.ndarray, ki: np.ndarray) -> tuple[float, float]:
    """(NMI, purity) of label indices ``fi`` against ``ki`` (equal lengths)."""
    C = cooccurrence(fi, ki)
    return (float(normalized_mutual_info_score(ki, fi)),
            float(C.max(axis=1).sum() / max(C.sum(), 1)))


def label_agreement(found: list[np.ndarray], known: list[np.ndarray],
                    segments: list[np.ndarray] | None = None, n_chance: int = 20,
                    seed: int = 0) -> dict:
    """How well discovered frame labels ``found`` match known labels ``known`` (one array per
    piece each): normalised mutual information (0–1) and purity (share of frames whose
    discovered label's most common known label is theirs).

    With the discovered ``segments`` (``[start, end, label]`` rows per piece), also the chance
    level: the same segments with their labels permuted at random (same durations, same label
    counts), mean of ``n_chance`` draws (``nmi_chance``, ``purity_chance``)."""
    f = np.concatenate([np.asarray(x) for x in found])
    _, ki = np.unique(np.concatenate([np.asarray(x) for x in known]), return_inverse=True)
    _, fi = np.unique(f, return_inverse=True)
    nmi, purity = _agreement(fi, ki)
    out = {"nmi": nmi, "purity": purity, "n_found": int(fi.max()) + 1,
           "n_known": int(ki.max()) + 1}
    if segments is not None:
        rng = np.random.default_rng(seed)
        allseg = [np.asarray(s, int) for s in segments]
        labs = np.concatenate([s[:, 2] for s in allseg])
        draws = []
        for _ in range(n_chance):
            perm = rng.permutation(labs)
            parts, k = [], 0
            for s in allseg:
                parts.append(np.repeat(perm[k:k + len(s)], s[:, 1] - s[:, 0]))
                k += len(s)
            draws.append(_agreement(np.concatenate(parts), ki))
        d = np.array(draws)
        out["nmi_chance"], out["purity_chance"] = float(d[:, 0].mean()), float(d[:, 1].mean())
    return out


def shift_test(a: list[np.ndarray], b: list[np.ndarray], n_shifts: int = 200,
               min_shift: int = 50, seed: int = 0) -> dict:
    """Is the co-occurrence of label streams ``a`` and ``b`` (per piece, equal lengths) more
    than chance?  The mutual information of the aligned streams against its distribution when
    every piece's ``b`` is circularly shifted by a random lag of at least ``min_shift`` frames
    (keeps each stream's own statistics and durations, breaks their alignment).

    Returns ``{"mi", "null_mean", "null_std", "z", "p"}`` (MI in bits; ``p`` the share of
    shifted MIs at or above the aligned one, with the usual +1 correction)."""
    rng = np.random.default_rng(seed)
    a = [np.asarray(x, int) for x in a]
    b = [np.asarray(x, int) for x in b]
    n_a = max(int(x.max()) for x in a if len(x)) + 1
    n_b = max(int(x.max()) for x in b if len(x)) + 1
    mi = mutual_information(cooccurrence(a, b, n_a, n_b))
    null = np.empty(n_shifts)
    for k in range(n_shifts):
        sb = []
        for x in b:
            n = len(x)
            lo = min(min_shift, max(n // 4, 1))
            lag = int(rng.integers(lo, max(n - lo, lo + 1))) if n > 1 else 0
            sb.append(np.roll(x, lag))
        null[k] = mutual_information(cooccurrence(a, sb, n_a, n_b))
    sd = float(null.std())
    return {"mi": mi, "null_mean": float(null.mean()), "null_std": sd,
            "z": float((mi - null.mean()) / sd) if sd > 0 else float("inf"),
            "p": float((1 + np.sum(null >= mi)) / (n_shifts + 1))}
