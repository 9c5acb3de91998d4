"""One long piece through the live engine, cut into blocks three ways: are the frames the same?

    OPENBLAS_NUM_THREADS=1 python bench/block_cuts.py [--data ../shared/data] [--seconds 280]
        [--style C] [--songs C/1.mp3,C/2.mp3] [--model F.ldm]

The corpus songs given (default: cha-cha songs in turn) are joined back to back without a
pause into one piece of at least ``--seconds`` (no pause: the tracker and the features run on
without starting afresh; the music gate may still end a dance in a quiet passage and start
another), then fed to :meth:`livedance.live.engine.LiveEngine.process_online` in 512-sample
blocks, in 512-sample blocks after a first one of 256 (every cut moved by 256 samples) and in
2048-sample blocks.  Prints, for each pair against the 512-sample run, the frames whose figure
differs, the frames whose joint angles differ (> 1e-9 rad) and the largest difference, and the
time of the first differing frame.  The rule the engine keeps: none.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from livedance.audio.io import load_audio  # noqa: E402
from livedance.learn.modelfile import default_model_path, load_model  # noqa: E402
from livedance.live.engine import SR, LiveEngine  # noqa: E402


def trimmed(y: np.ndarray, db: float = -35.0, hop: int = 256) -> np.ndarray:
    """``y`` without its quiet start and end (hops below ``db`` dB RMS re full scale), so that
    songs joined make one piece (the engine's level gate ends a section after 2 s at -50 dB)."""
    n = len(y) // hop
    rms = np.sqrt(np.mean(y[: n * hop].reshape(n, hop).astype(np.float64) ** 2, axis=1))
    loud = np.flatnonzero(20 * np.log10(np.maximum(rms, 1e-12)) > db)
    return y[loud[0] * hop:(loud[-1] + 1) * hop] if len(loud) else y[:0]


def long_piece(data: Path, names: list[str], seconds: float) -> np.ndarray:
    """The songs ``names`` (paths under ``data/choreonet/music``), trimmed, joined without a
    pause, looping until at least ``seconds`` s; mono float32 at :data:`SR`."""
    out, n = [], 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ys = [trimmed(load_audio(data / "choreonet" / "music" / s, sr=SR,
                                 allow_truncated=True)[0]) for s in names]
    while n < seconds * SR:
        for y in ys:
            out.append(y.astype(np.float32))
            n += len(y)
            if n >= seconds * SR:
                break
    return np.concatenate(out)


def run(model, y: np.ndarray, first: int, block: int, style: str | None):
    """Frames of ``y`` fed as a first block of ``first`` samples, then ``block``-sample ones;
    returns ``(times (n,) s, labels (n,), angles (n, dof) rad, CPU s, waits)``: ``waits`` the
    figures whose decision waited for measure frames past its horizon beat."""
    eng = LiveEngine(model, fps=60, style=style)
    c0 = time.process_time()
    out = eng.process_online(y[:first]) if first else []
    for i in range(first, len(y), block):
        out += eng.process_online(y[i:i + block])
    out += eng.finish()
    cpu = time.process_time() - c0
    waits = sum(getattr(d.choreo, "waits", -1) for d in eng.dances)  # -1 a dance: not counted
    secs = [eng.sections[i] for i in range(eng.sections.start, len(eng.sections))]
    # one piece: the analysis never started afresh (the music gate may end a dance in a quiet
    # passage and start another, on the same analysis)
    assert all(s.origin == 0.0 for s in secs), [(s.start, s.origin) for s in secs]
    return (np.array([f.time_s for f in out]), np.array([f.label for f in out]),
            np.array([f.angles for f in out]), cpu, waits)


def compare(a, b) -> str:
    n = min(len(a[0]), len(b[0]))
    lab = a[1][:n] != b[1][:n]
    d = np.abs(a[2][:n, 3:] - b[2][:n, 3:]).max(axis=1)  # joint angles (not the root's place)
    ang = d > 1e-9
    first = a[0][np.flatnonzero(lab | ang)[0]] if (lab | ang).any() else float("nan")
    return (f"{n} frames (lengths {len(a[0])}/{len(b[0])}): figure differs in {int(lab.sum())}, "
            f"angles in {int(ang.sum())}, max |d angle| {d.max():.3g} rad, "
            f"first at {first:.2f} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--seconds", type=float, default=280.0)
    ap.add_argument("--style", default="C", help="dance this style ('' : classified)")
    ap.add_argument("--songs", default="C/1.mp3,C/2.mp3,C/3.mp3")
    ap.add_argument("--model", default=None, help="model file (default: the shipped one)")
    args = ap.parse_args()
    y = long_piece(Path(args.data), args.songs.split(","), args.seconds)
    path = args.model or default_model_path()
    model = load_model(path)
    print(f"piece: {len(y) / SR:.1f} s ({args.songs}), model {path}", flush=True)
    style = args.style or None
    ref = run(model, y, 0, 512, style)
    print(f"512:        {len(ref[0])} frames, {ref[3]:.1f} s CPU, waits {ref[4]}", flush=True)
    for name, first, block in (("256+512", 256, 512), ("2048", 0, 2048)):
        r = run(model, y, first, block, style)
        print(f"{name:11} {compare(ref, r)} ({r[3]:.1f} s CPU, waits {r[4]})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
