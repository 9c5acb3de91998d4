"""Cost of the live engine per second of music, against its own audio front end.

    python bench/live_engine.py [--seconds 60] [--block 512] [--song FILE]

Feeds a synthetic 120-BPM tune (or ``--song``, decoded at 22.05 kHz) block by block through
(a) the audio front end alone — online beat tracker + MFCC + CSCC, the baseline — and (b) the
whole :class:`livedance.live.engine.LiveEngine` with the shipped model (style given, and
classified with its re-checks; 60 fps output, foot planting), and prints × real time, the
share of one core, and (b)/(a).  Run it with ``OPENBLAS_NUM_THREADS=1`` (one core, as on
stage).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from livedance.audio.beats import OnlineBeatTracker  # noqa: E402
from livedance.audio.features import CSCC, MFCC  # noqa: E402
from livedance.live.engine import SR, LiveEngine  # noqa: E402


def front_end(y: np.ndarray, block: int) -> float:
    tr, mf, cs = OnlineBeatTracker(SR), MFCC(SR), CSCC(SR)
    t = time.perf_counter()
    for i in range(0, len(y), block):
        b = y[i:i + block]
        tr.process_online(b)
        mf.process_online(b)
        cs.process_online(b)
    return time.perf_counter() - t


def engine(y: np.ndarray, block: int, model, style: str | None) -> tuple[float, int, int]:
    eng = LiveEngine(model, fps=60, style=style)
    t = time.perf_counter()
    n = 0
    for i in range(0, len(y), block):
        n += len(eng.process_online(y[i:i + block]))
    n += len(eng.finish())
    return time.perf_counter() - t, n, len(eng.state.figures)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--block", type=int, default=512)
    ap.add_argument("--song", help="an audio file instead of the synthetic tune")
    ap.add_argument("--style", default="C")
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    from livedance.learn.modelfile import default_model_path, load_model

    model = load_model(default_model_path())
    if a.song:
        from livedance.audio.io import load_audio

        y, _ = load_audio(a.song, sr=SR, duration=a.seconds)
    else:
        from livedance.audio.synth import make_tune

        y = make_tune(bpm=120, meter=4, bars=int(a.seconds / 2), sr=SR, seed=1).y
    dur = len(y) / SR
    fe = min(front_end(y, a.block) for _ in range(a.repeat))
    runs = [engine(y, a.block, model, a.style) for _ in range(a.repeat)]
    en, frames, figs = min(runs)
    auto = min(engine(y, a.block, model, None) for _ in range(a.repeat))[0]
    print(f"{dur:.0f} s of audio, {a.block}-sample blocks at {SR} Hz, {frames} frames at 60 fps, "
          f"{figs} figures")
    print(f"{'stage':38s}{'x real time':>12s}{'% of a core':>13s}")
    print(f"{'audio front end (beats+MFCC+CSCC)':38s}{dur / fe:12.0f}{100 * fe / dur:13.2f}")
    print(f"{'live engine, style ' + a.style:38s}{dur / en:12.0f}{100 * en / dur:13.2f}")
    print(f"{'live engine, style classified':38s}{dur / auto:12.0f}{100 * auto / dur:13.2f}")
    print(f"engine / front end: {en / fe:.2f} (style given), {auto / fe:.2f} (classified, "
          "re-checked every 16 s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
