"""Corpus load time (cold cache vs. warm cache) and per-style counts of the ChoreoNet corpus.

Usage: python bench/corpus_load.py [../shared/data/choreonet]
The cold run uses a fresh temporary cache directory; the warm run reuses it.
"""

from __future__ import annotations

import sys
import tempfile
import time
import warnings
from pathlib import Path

from livedance.cli.corpus import summarise
from livedance.corpus import load_corpus
from livedance.data.corpus import STYLES


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("../shared/data/choreonet")
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as cache:
        t0 = time.perf_counter()
        c = load_corpus(root, progress=False, cache_path=cache)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        load_corpus(root, progress=False, cache_path=cache)
        warm = time.perf_counter() - t0
    print(f"load_corpus cold {cold:.2f} s, cached {warm:.2f} s (cached/cold {warm / cold:.3f})")
    s = summarise(c)
    print(f"\n{'style':8s} {'pieces':>6s} {'poor fit':>8s} {'figures':>7s} {'w/ takes':>8s} "
          f"{'instances':>9s} {'beats':>6s} {'music min':>9s} {'takes':>5s} {'motion min':>10s}")
    for st, d in s["styles"].items():
        print(f"{STYLES.get(st, st):8s} {d['pieces']:6d} {d['pieces_poor_fit']:8d} "
              f"{d['figures']:7d} {d['figures_with_takes']:8d} {d['figure_instances']:9d} "
              f"{d['beats']:6d} {d['music_minutes']:9.1f} {d['takes']:5d} "
              f"{d['motion_minutes']:10.2f}")
    print(f"\nFK error over all take frames: {s['fk_rms_mm']} mm RMS; skeleton "
          f"{s['skeleton']['joints']} joints, {s['skeleton']['dof']} values/frame, canonical "
          f"height {s['skeleton']['height_m']} m from {s['skeleton']['subjects']} captures")


if __name__ == "__main__":
    main()
