"""Cross-validated choreography and style evaluation on the shared ChoreoNet corpus (§6.4).

    python bench/learn_eval.py [--folds 5] [--data ../shared/data] [--jobs 2]

Prints the L0–L3 table per scenario for (a) the full pipeline (classified style), (b) the
true style and (c) the true style with the expert's figure boundaries given (the thesis'
setting), each scenario's penalty as a ratio of the only-transition baseline measured in the
same run, and the style accuracy with the MFCC-only classifier (thesis) against the
MFCC + rhythm default and the majority-class baseline.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _data import choreonet_songs  # noqa: E402

from livedance.learn.evaluation import cross_validate, format_report  # noqa: E402


def ratios(res: dict) -> str:
    base = res["scenarios"]["transition"]["penalty"]
    return "  ".join(f"{sc} {r['penalty'] / base:.3f}" for sc, r in res["scenarios"].items())


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2, help="processes (2)")
    a = ap.parse_args()
    songs = choreonet_songs(a.data, music_only=True)  # as `livedance evaluate`
    if songs is None:
        return 0
    t = time.time()
    full = cross_validate(songs, a.folds, a.seed, n_jobs=a.jobs)
    print("== pipeline (style from the classifier) ==")
    print(format_report(full))
    print("penalty / only-transition penalty:", ratios(full))
    oracle = cross_validate(songs, a.folds, a.seed, oracle_style=True, n_jobs=a.jobs)
    print("\n== true style (figure models alone) ==")
    print(format_report(oracle))
    print("penalty / only-transition penalty:", ratios(oracle))
    given = cross_validate(songs, a.folds, a.seed, oracle_style=True, n_jobs=a.jobs,
                           segmentation="reference")
    print("\n== true style, expert's figure boundaries given (thesis setting) ==")
    print(format_report(given))
    print("penalty / only-transition penalty:", ratios(given))
    mfcc_only = cross_validate(songs, a.folds, a.seed, scenarios=("best",),
                               config={"style_rhythm_weight": 0.0}, n_jobs=a.jobs)
    styles = [s.perf.style for s in songs]
    majority = max(styles.count(x) for x in set(styles)) / len(styles)
    print(f"\nstyle accuracy: MFCC+rhythm {100 * full['style']['accuracy']:.1f} %, "
          f"MFCC only (thesis) {100 * mfcc_only['style']['accuracy']:.1f} %, "
          f"majority class {100 * majority:.1f} %")
    print(f"bench time {time.time() - t:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
