"""Ablation of the acoustic weight w of the segmental decoder (true style, best path).

    python bench/learn_ablation.py [--weights 0 0.01 0.05 0.2 1]

w = 0 decodes with the choreography model C alone (the baseline of this run); the default is
0.05 (acoustic log-likelihoods in nats per second).  Prints the L0–L3 counts, the penalty per
measure and the ratio of each penalty to the w = 0 baseline.  The default was fixed before this
ablation was run; the ablation is for reading, not for choosing w on the test folds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _data import choreonet_songs  # noqa: E402

from livedance.learn.evaluation import cross_validate  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--weights", type=float, nargs="+", default=[0.0, 0.01, 0.05, 0.2, 1.0])
    a = ap.parse_args()
    songs = choreonet_songs(a.data)
    if songs is None:
        return 0
    base = None
    print(f"{'w':>6} {'L0':>5} {'L1':>5} {'L2':>5} {'L3':>5} {'per measure':>12} {'ratio':>7}")
    for w in a.weights:
        r = cross_validate(songs, 5, 0, scenarios=("best",), oracle_style=True, n_jobs=2,
                           config={"acoustic_weight": w})["scenarios"]["best"]
        base = base or r["penalty"]
        print(f"{w:6.3f} {r['L0']:5d} {r['L1']:5d} {r['L2']:5d} {r['L3']:5d} "
              f"{r['penalty_per_measure']:12.3f} {r['penalty'] / base:7.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
