"""How much do the musical-measure models H^m know? Figure identification on given segments.

    python bench/learn_hm_identification.py

For every figure of every held-out piece (5 folds by piece, true style, the expert's own
segmentation), the figure whose H^m scores its music highest is compared with the expert's.
Baselines measured in the same run: the most frequent training figure of the style, and the
bigram's best guess given the previous (true) figure.  Also top-3 accuracy.
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _data import choreonet_songs  # noqa: E402

from livedance.learn.evaluation import fold_assignment  # noqa: E402
from livedance.learn.model import (  # noqa: E402
    DEFAULT_CONFIG,
    _fit_measure,
    figure_frames,
    song_labels,
)


def main() -> int:
    songs = choreonet_songs(ROOT.parent / "shared" / "data")
    if songs is None:
        return 0
    fold = fold_assignment(songs, 5, 0)
    n = top1 = top3 = prior = bigram = 0
    for k in range(5):
        train = [s for s, f in zip(songs, fold, strict=True) if f != k]
        hm = _fit_measure(train, dict(DEFAULT_CONFIG))
        counts = Counter(lab for s in train for lab, _, _ in song_labels(s.perf))
        nxt: dict[str, Counter] = {}
        for s in train:
            labs = [lab for lab, _, _ in song_labels(s.perf)]
            for a, b in zip(labs[:-1], labs[1:], strict=True):
                nxt.setdefault(a, Counter())[b] += 1
        for s, f in zip(songs, fold, strict=True):
            if f != k:
                continue
            st = s.perf.style
            cands = [lab for lab in hm.labels_ if lab.startswith(st + "-")]
            best_prior = max(cands, key=lambda c: counts[c])
            prev = None
            for lab, b0, nb in song_labels(s.perf):
                a, b = figure_frames(s, b0, b0 + nb)
                if b - a < 2:
                    prev = lab
                    continue
                sc = np.array([hm.segment_score(s.X[a:b], c) for c in cands])
                order = [cands[i] for i in np.argsort(-sc)]
                n += 1
                top1 += order[0] == lab
                top3 += lab in order[:3]
                prior += best_prior == lab
                if prev in nxt:
                    bigram += nxt[prev].most_common(1)[0][0] == lab
                prev = lab
    print(f"{n} held-out figures (true style, expert segmentation)")
    print(f"H^m top-1 {100 * top1 / n:.1f} %, top-3 {100 * top3 / n:.1f} %")
    print(f"baselines: most frequent figure {100 * prior / n:.1f} %, "
          f"bigram from the true previous figure {100 * bigram / n:.1f} %")
    print(f"ratio H^m top-1 / most-frequent baseline {top1 / max(prior, 1):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
