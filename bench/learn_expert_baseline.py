"""What penalty an *expert* choreography gets when it is not the one danced to this piece.

    python bench/learn_expert_baseline.py [--data ../shared/data] [--folds 5]

Issue 5 asks for a best-path penalty of ≤ 0.56 per measure (the thesis' figure on its kasik
corpus).  This puts the ChoreoNet figure in context: for every piece, every *other* expert
choreography of the same style (ChoreoNet's experts made one per piece) is laid onto it from
its first figure on, repeated if shorter, and assessed with the same L0–L3 levels and
exchangeable groups as ``livedance evaluate``.  An expert choreography is coherent with the
style and, by the dataset's design, with music of that style — if its penalty is far above
0.56, the target asks for the one choreography danced to the piece, which the music does not
determine.  Printed in the same run: the cross-validated best path (true style), the majority
figure of the style on every measure, and the other experts (mean and best per piece).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _data import choreonet_songs  # noqa: E402

from livedance.learn.evaluation import Assessor, cross_validate, measure_starts  # noqa: E402
from livedance.learn.exchange import ExchangeableFigures  # noqa: E402
from livedance.learn.model import (  # noqa: E402
    DEFAULT_CONFIG,
    beat_labels,
    exchange_pieces,
    song_labels,
)


def laid_onto(q_labels, start: int, end: int):
    """``q``'s figures moved to start at beat ``start`` and repeated up to ``end``."""
    q0 = q_labels[0][1]
    span = q_labels[-1][1] + q_labels[-1][2] - q0
    out, shift = [], start
    while shift < end:
        out += [(lab, b - q0 + shift, n) for lab, b, n in q_labels]
        shift += span
    return out


def levels(assess, ref_at, syn_at) -> np.ndarray:
    return np.array([assess.level(r, h) for r, h in zip(ref_at, syn_at, strict=True)])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--folds", type=int, default=5)
    a = ap.parse_args()
    songs = choreonet_songs(a.data, music_only=True)
    if songs is None:
        return 0
    danced = [s for s in songs if s.perf.figures]
    cfg = dict(DEFAULT_CONFIG)
    ref_x = ExchangeableFigures(n_frames=cfg["x_n_frames"], max_clusters=cfg["x_max_clusters"],
                                min_count=cfg["x_min_count"],
                                min_lift=cfg["x_min_lift"]).fit(exchange_pieces(danced))
    assess = Assessor(danced, ref_x)
    rows = {"other expert (mean)": [], "other expert (best per piece)": [],
            "majority figure of the style": []}
    counts = {k: np.zeros(4, int) for k in rows}
    for s in danced:
        p = s.perf
        ref = song_labels(p)
        meter = int(np.max(p.beat_in_bar))
        ms = measure_starts(ref, meter)
        end = ref[-1][1] + ref[-1][2]
        ref_at = beat_labels(ref, end + 1)[ms]
        others = [o for o in danced if o.perf.style == p.style and o.perf.id != p.id]
        per_q = []
        for o in others:
            syn = laid_onto(song_labels(o.perf), ref[0][1], end)
            lv = levels(assess, ref_at, beat_labels(syn, end + 1)[ms])
            per_q.append(lv)
            counts["other expert (mean)"] += np.bincount(lv, minlength=4)
        if per_q:
            rows["other expert (mean)"].append((np.mean([lv.sum() for lv in per_q]), len(ms)))
            best = min(per_q, key=lambda lv: lv.sum())
            rows["other expert (best per piece)"].append((best.sum(), len(ms)))
            counts["other expert (best per piece)"] += np.bincount(best, minlength=4)
        # the style's most frequent figure (by measures) in the *other* pieces
        freq: dict[str, int] = {}
        for o in others:
            r = song_labels(o.perf)
            oe = r[-1][1] + r[-1][2]
            for lab in beat_labels(r, oe + 1)[measure_starts(r, meter)]:
                if lab:
                    freq[lab] = freq.get(lab, 0) + 1
        if freq:
            top = max(freq, key=freq.get)
            lv = levels(assess, ref_at, np.full(len(ms), top, dtype=object))
            rows["majority figure of the style"].append((lv.sum(), len(ms)))
            counts["majority figure of the style"] += np.bincount(lv, minlength=4)
    res = cross_validate(songs, a.folds, 0, scenarios=("best", "transition"), oracle_style=True,
                         n_jobs=2)
    print(f"{len(danced)} pieces; unit = measure; levels L0 exact, L1 exchangeable, L2 same "
          "piece, L3 none (penalty 0–3)")
    print(f"{'choreography':34s} {'L0':>5s} {'L1':>5s} {'L2':>5s} {'L3':>5s} "
          f"{'per measure':>12s} {'/ best path':>12s}")
    bp_pm = res["scenarios"]["best"]["penalty_per_measure"]
    for name, key in (("best path (CV, true style)", "best"),
                      ("only-transition (CV, true style)", "transition")):
        r = res["scenarios"][key]
        L = [r["L0"], r["L1"], r["L2"], r["L3"]]
        pm = r["penalty_per_measure"]
        print(f"{name:34s} {L[0]:5d} {L[1]:5d} {L[2]:5d} {L[3]:5d} {pm:12.3f} {pm / bp_pm:12.3f}")
    for name, vals in rows.items():
        tot_pen = sum(v for v, _ in vals)
        tot_m = sum(m for _, m in vals)
        L = counts[name]
        pm = tot_pen / max(tot_m, 1)
        print(f"{name:34s} {L[0]:5d} {L[1]:5d} {L[2]:5d} {L[3]:5d} {pm:12.3f} {pm / bp_pm:12.3f}")
    print("(the 'mean' row's level counts add up every other expert's; its per-measure penalty "
          "is the mean over them)")
    print("thesis target (its kasik corpus): 0.56 per measure")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
