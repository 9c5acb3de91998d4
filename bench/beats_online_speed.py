"""Speed of the online beat tracker per block size, against the offline tracker in the same run.

    python bench/beats_online_speed.py [AUDIO ...] [--sr 44100] [--seconds 30] [--repeat 3] [--cues]

Each piece (default: ChoreoNet ``C/1.mp3`` and GTZAN ``blues.00000`` from ``/work/shared/data``,
or a synthetic tune where those are absent) is loaded at ``--sr`` and cut to ``--seconds``.
The online tracker is fed blocks of 256, 512, 1024 and 2048 samples (issue 3 asks for
>= 100x real time at 512 samples, 44.1 kHz, one core); the offline (Viterbi) tracker runs on
the whole signal.  Printed: x real time from the process's CPU time (best of ``--repeat``, one
core: BLAS threads are off), its ratio to the offline tracker's x real time measured in the
same run, and whether the beats equal those of the 512-sample run within 1 µs (they should:
the online path is block-size invariant).  Decoding is excluded.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DATA = Path("/work/shared/data")
DEFAULT = [DATA / "choreonet/music/C/1.mp3", DATA / "beats/gtzan/blues.00000.flac"]
BLOCKS = (256, 512, 1024, 2048)


def best_cpu(fn, repeat: int) -> tuple[float, object]:
    """Smallest CPU time (s) of ``repeat`` calls of ``fn`` and the last result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


def online(y: np.ndarray, sr: int, block: int, activation="default") -> np.ndarray:
    from livedance.audio.beats import OnlineBeatTracker

    tr = OnlineBeatTracker(sr, activation=activation)
    beats = []
    for i in range(0, len(y), block):
        beats += [e.time for e in tr.process_online(y[i:i + block])]
    beats += [e.time for e in tr.finish()]
    return np.asarray(beats)


def offline(y: np.ndarray, sr: int) -> np.ndarray:
    from livedance.audio.beats import OfflineBeatTracker

    return OfflineBeatTracker(sr).process(y).beats


def pieces(paths: list[Path], sr: int, seconds: float) -> list[tuple[str, np.ndarray]]:
    from livedance.audio.io import load_audio

    out = [(str(p), load_audio(p, sr=sr, duration=seconds)[0]) for p in paths if p.is_file()]
    if not out:
        from livedance.audio.synth import make_tune

        t = make_tune(120, 4, bars=int(seconds / 2), sr=sr, seed=0)
        out = [("synthetic tune, 120 BPM", t.y.astype(np.float32))]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("audio", nargs="*", type=Path)
    ap.add_argument("--sr", type=int, default=44100)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cues", action="store_true", help="also time the online tracker with the "
                    "hand-made cues (activation=None), 512-sample blocks")
    args = ap.parse_args(argv)
    items = pieces(args.audio or DEFAULT, args.sr, args.seconds)
    total = sum(len(y) for _, y in items) / args.sr
    t_off = 0.0
    t_on = dict.fromkeys(BLOCKS, 0.0)
    same = dict.fromkeys(BLOCKS, True)
    t_cues = 0.0
    for _name, y in items:
        if args.cues:
            t, _ = best_cpu(lambda y=y: online(y, args.sr, 512, None), args.repeat)
            t_cues += t
        t, _ = best_cpu(lambda y=y: offline(y, args.sr), args.repeat)
        t_off += t
        ref = None
        for b in (512,) + tuple(x for x in BLOCKS if x != 512):
            t, beats = best_cpu(lambda y=y, b=b: online(y, args.sr, b), args.repeat)
            t_on[b] += t
            if ref is None:
                ref = beats
            same[b] &= len(beats) == len(ref) and bool(np.all(np.abs(beats - ref) <= 1e-6))
    print(f"{len(items)} pieces, {total:.0f} s of audio at {args.sr} Hz, best of {args.repeat}, "
          "one core")
    for name, _ in items:
        print(f"  {name}")
    off = total / t_off
    hdr = f"{'tracker':26s} {'x RT (cpu)':>11s} {'vs offline':>11s} {'beats = 512-block run':>22s}"
    print(hdr)
    print("-" * len(hdr))
    print(f"{'offline (Viterbi)':26s} {off:11.0f} {1.0:10.2f}x {'-':>22s}")
    for b in BLOCKS:
        x = total / t_on[b]
        print(f"{f'online, {b}-sample blocks':26s} {x:11.0f} {x / off:10.2f}x "
              f"{'yes' if same[b] else 'NO':>22s}")
    if args.cues:
        x = total / t_cues
        print(f"{'online (cues), 512 blocks':26s} {x:11.0f} {x / off:10.2f}x {'-':>22s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
