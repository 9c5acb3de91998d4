"""Thesis ch. 4 on the shared ChoreoNet corpus: unsupervised motion and music patterns and their
co-occurrence, against baselines measured in the same run.

    python bench/discovery.py [--data ../shared/data] [--styles C R T] [--parts]

For every style with capture (cha-cha, rumba, tango) and stream (whole-body joint displacements,
MFCC; with ``--parts`` the arms and legs): the parallel HMM with M chosen by the alpha/beta
crossing, and how well its patterns match the expert's figure labels (NMI, purity) against
(a) chance — the same segments with their labels shuffled — and (b) frame-wise k-means with the
same M on the same projected features (no temporal model).  Then the music x motion (and body
part) co-occurrence: mutual information against circular shifts.  Last, the streaming
segmenter's speed (x real time) against the whole-stream Viterbi on the same stream.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from livedance.learn import discovery as dsc  # noqa: E402
from livedance.learn.hmm import kmeans  # noqa: E402


def kmeans_labels(model: dsc.ParallelHMM, X: list[np.ndarray], seed: int) -> list[np.ndarray]:
    Z = [model.transform(x) for x in X]
    allZ = np.concatenate(Z)
    C = kmeans(allZ, model.n_branches, np.random.default_rng(seed), n_iter=30)
    return [np.argmin(((z[:, None, :] - C[None]) ** 2).sum(-1), axis=1) for z in Z]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--styles", nargs="*", default=["C", "R", "T"])
    ap.add_argument("--parts", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    root = Path(a.data) / "choreonet"
    if not root.is_dir():
        print(f"skip: {root} not found")
        return 0
    from livedance.corpus import load_corpus

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        corpus = load_corpus(root, progress=False)
        pieces = dsc.corpus_pieces(corpus, a.styles)
    streams = ["motion", "music"] + (list(dsc.BODY_PARTS) if a.parts else [])
    print("style stream      M  segs  mean s   NMI  chance  k-means  x chance  x k-means"
          "   purity  chance")
    t0 = time.time()
    results = {}
    for st in sorted(pieces):
        r = dsc.analyse(pieces[st], streams, seed=a.seed)
        results[st] = r
        for name, s in r["streams"].items():
            X = [dsc._stream(p, name) for p in pieces[st]]
            km = kmeans_labels(r["_models"][name], X, a.seed)
            ag_km = dsc.label_agreement(km, [p.figures for p in pieces[st]])
            f = s["figures"]
            print(f"{st:5s} {name:10s} {s['branches']:2d} {s['segments']:5d} "
                  f"{s['mean_segment_s']:6.2f}  {f['nmi']:.3f}   {f['nmi_chance']:.3f}    "
                  f"{ag_km['nmi']:.3f}     {f['nmi'] / f['nmi_chance']:5.2f}      "
                  f"{f['nmi'] / max(ag_km['nmi'], 1e-9):5.2f}    {f['purity']:.3f}   "
                  f"{f['purity_chance']:.3f}")
    print(f"(fitting {time.time() - t0:.0f} s)")
    print("\nco-occurrence: mutual information (bits) against circular shifts of the columns")
    print("style rows       cols        MI      shifted        z      p")
    for st, r in results.items():
        for pr in r["pairs"]:
            print(f"{st:5s} {pr['rows']:10s} {pr['cols']:10s} {pr['mi']:.4f}  {pr['null_mean']:.4f}"
                  f"+-{pr['null_std']:.4f} {pr['z']:6.1f}  {pr['p']:.3f}")
    # streaming cost against the whole-stream Viterbi (same model and stream)
    st = sorted(results)[0]
    h = results[st]["_models"]["music"]
    X = pieces[st][0].music
    dur = len(X) / pieces[st][0].fps
    t = time.perf_counter()
    whole = h.segment(X)
    tw = time.perf_counter() - t
    seg = h.segmenter()
    t = time.perf_counter()
    for i in range(0, len(X), 5):  # 0.2 s blocks at 25 fps
        seg.process_online(X[i:i + 5])
    seg.finish()
    fin = seg.result()
    to = time.perf_counter() - t
    same = np.array_equal(fin.labels, whole.labels)
    print(f"\nsegmenting {dur:.0f} s of {st} music (M = {h.n_branches}): whole stream "
          f"{dur / tw:.0f}x real time, streamed in 0.2-s blocks {dur / to:.0f}x "
          f"({to / tw:.2f} of the whole-stream time); same labels: {same}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
