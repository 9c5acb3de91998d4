"""Benchmark MFCC and CSCC extraction speed against librosa, measured in the same run.

    python bench/features.py [AUDIO ...] [--seconds 60] [--repeat 5]

Without files it uses a synthetic tune (and the GTZAN clips of ../shared/data if present).
Prints × real time on one core (BLAS/FFT threads pinned to 1) and the ratio of livedance's speed
to librosa's MFCC (same 25 ms / 10 ms / 20-band settings, and librosa's defaults) and to
librosa's chroma_stft (same 10 ms hop, and defaults).  Ratio > 1 means livedance is faster.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from livedance.audio.features import CSCC, MFCC  # noqa: E402
from livedance.audio.io import load_audio  # noqa: E402
from livedance.audio.synth import make_tune  # noqa: E402

SR = 22050


def best_time(fn, repeat: int) -> float:
    fn()  # warm-up (caches, librosa's numba compilation)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("files", nargs="*")
    ap.add_argument("--seconds", type=float, default=60.0, help="signal length to time (60)")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    import librosa

    if args.files:
        y = np.concatenate([load_audio(f, sr=SR)[0] for f in args.files])
    else:
        y = make_tune(bpm=124, bars=64, sr=SR, seed=3).y
        gtzan = Path(__file__).resolve().parents[2] / "shared" / "data" / "beats" / "gtzan"
        if gtzan.exists():
            y = np.concatenate([y] + [load_audio(f, sr=SR)[0] for f in
                                      sorted(gtzan.glob("*.flac"))[:3]])
    reps = int(np.ceil(args.seconds * SR / len(y)))
    y = np.tile(y, reps)[: int(args.seconds * SR)]
    dur = len(y) / SR
    win, hop = int(0.025 * SR + 0.5), int(0.010 * SR + 0.5)

    mf, cs = MFCC(SR), CSCC(SR)
    rows = {
        "livedance MFCC (39)": best_time(lambda: mf.process(y), args.repeat),
        "livedance CSCC (36)": best_time(lambda: cs.process(y), args.repeat),
        "librosa mfcc, same settings": best_time(lambda: librosa.feature.mfcc(
            y=y, sr=SR, n_mfcc=13, n_fft=1024, win_length=win, hop_length=hop, n_mels=20,
            htk=True, window="hamming", center=False), args.repeat),
        "librosa mfcc, defaults (hop 512)": best_time(
            lambda: librosa.feature.mfcc(y=y, sr=SR, n_mfcc=13), args.repeat),
        "librosa chroma_stft, hop 10 ms": best_time(lambda: librosa.feature.chroma_stft(
            y=y, sr=SR, n_fft=4096, hop_length=hop), args.repeat),
        "librosa chroma_stft, defaults": best_time(
            lambda: librosa.feature.chroma_stft(y=y, sr=SR), args.repeat),
    }
    # streaming form, 512-sample blocks (what the live path does)
    def online(ext):
        ext.reset()
        for i in range(0, len(y), 512):
            ext.process_online(y[i : i + 512])
        ext.finish()

    rows["livedance MFCC online, 512-sample blocks"] = best_time(lambda: online(mf), 2)
    rows["livedance CSCC online, 512-sample blocks"] = best_time(lambda: online(cs), 2)

    print(f"signal: {dur:.0f} s at {SR} Hz, best of {args.repeat}, 1 thread\n")
    print(f"{'extractor':44s} {'seconds':>8s} {'x real time':>12s}")
    for k, t in rows.items():
        print(f"{k:44s} {t:8.3f} {dur / t:12.0f}")
    lm, lc = rows["librosa mfcc, same settings"], rows["librosa chroma_stft, hop 10 ms"]
    print("\nratios (livedance speed / librosa speed; > 1 = faster):")
    print(f"  MFCC vs librosa mfcc, same settings   : {lm / rows['livedance MFCC (39)']:.2f}")
    print(f"  MFCC vs librosa mfcc, defaults        : "
          f"{rows['librosa mfcc, defaults (hop 512)'] / rows['livedance MFCC (39)']:.2f}")
    print(f"  CSCC vs librosa chroma_stft, 10 ms hop: {lc / rows['livedance CSCC (36)']:.2f}")
    print(f"  CSCC vs librosa chroma_stft, defaults : "
          f"{rows['librosa chroma_stft, defaults'] / rows['livedance CSCC (36)']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
