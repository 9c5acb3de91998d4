"""The live engine's frames of two checkouts compared, field by field (a speed-up's check).

    python bench/frames_same.py dump OUT.npz [--seconds 90] [--block 512]
    python bench/frames_same.py compare DIR_A DIR_B [--seconds 90] [--block 512]

``dump`` runs :class:`livedance.live.engine.LiveEngine` (the shipped model, 60 fps, read-ahead
0, no worker thread) block by block on the first ``--seconds`` of a cha-cha (C/1) and a rumba
(R/1), each with style ``C`` given and with the style classified, and writes every frame's
fields (angles, time, beat, bar position, meter, tempo, phase, beat time, figure, style, the
beat and figure starts, the events).  ``compare`` dumps with each checkout's package (run as a
subprocess from that checkout's root) and prints, per run, whether the frames are
bit-identical, else the largest difference of each numeric field and the count of differing
text fields; it exits 1 if any differs.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: the shared data (``LIVEDANCE_SHARED``, as the tests read it; else ``../shared/data``)
DATA = Path(os.environ.get("LIVEDANCE_SHARED", ROOT.parent / "shared" / "data"))
SONGS = {"C1": DATA / "choreonet" / "music" / "C" / "1.mp3",
         "R1": DATA / "choreonet" / "music" / "R" / "1.mp3"}
NUMERIC = ("angles", "index", "row", "time_s", "beat", "beat_in_bar", "meter", "bpm",
           "bar_phase", "beat_time", "beat_start", "beat_start_time", "beat_start_bib")
TEXT = ("label", "style", "figure_start", "events")


def dump(out: str, seconds: float, block: int) -> None:
    sys.path.insert(0, os.getcwd())
    from livedance.audio.io import stream_audio
    from livedance.learn.modelfile import default_model_path, load_model
    from livedance.live.engine import SR, LiveEngine

    model = load_model(default_model_path())
    res = {}
    for song, path in SONGS.items():
        for style in ("C", None):
            eng = LiveEngine(model, fps=60, style=style, read_ahead=0.0)
            frames, n = [], 0
            for b in stream_audio(path, SR, block):
                if n >= seconds * SR:
                    break
                frames += eng.process_online(b)
                n += len(b)
            frames += eng.finish()
            key = f"{song}_{style or 'auto'}"
            for f in NUMERIC:
                res[f"{key}.{f}"] = np.array([np.nan if getattr(fr, f) is None
                                              else getattr(fr, f) for fr in frames]
                                             if f != "angles" else
                                             [fr.angles for fr in frames], dtype=float)
            for f in TEXT:
                res[f"{key}.{f}"] = np.array([repr(getattr(fr, f)) for fr in frames])
    np.savez(out, **res)


def compare(a: str, b: str, seconds: float, block: int) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        outs = []
        for i, root in enumerate((a, b)):
            out = str(Path(tmp) / f"{i}.npz")
            env = dict(os.environ, PYTHONPATH=str(Path(root).resolve()))
            subprocess.run([sys.executable, str(Path(__file__).resolve()), "dump", out,
                            "--seconds", str(seconds), "--block", str(block)],
                           cwd=root, env=env, check=True)
            outs.append(dict(np.load(out)))
    A, B = outs
    bad = 0
    for run in sorted({k.split(".")[0] for k in A}):
        n = len(A[f"{run}.time_s"])
        if n != len(B[f"{run}.time_s"]):
            print(f"{run}: {n} frames against {len(B[f'{run}.time_s'])}: DIFFERS")
            bad += 1
            continue
        diffs = []
        for f in NUMERIC:
            x, y = A[f"{run}.{f}"], B[f"{run}.{f}"]
            if not np.array_equal(x, y, equal_nan=True):
                d = np.abs(x - y)
                diffs.append(f"{f} max |diff| {np.nanmax(d):.3g}")
        for f in TEXT:
            k = int(np.sum(A[f"{run}.{f}"] != B[f"{run}.{f}"]))
            if k:
                diffs.append(f"{f} {k} frames differ")
        bad += bool(diffs)
        danced = int(np.sum(A[f"{run}.label"] != repr("")))
        print(f"{run}: {n} frames ({danced} dancing): "
              + ("bit-identical" if not diffs else "DIFFERS: " + "; ".join(diffs)))
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump")
    d.add_argument("out")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    for p in (d, c):
        p.add_argument("--seconds", type=float, default=90.0)
        p.add_argument("--block", type=int, default=512)
    args = ap.parse_args()
    if not all(p.exists() for p in SONGS.values()):
        print("skip: songs not found")
        return 0
    if args.cmd == "dump":
        dump(args.out, args.seconds, args.block)
        return 0
    return compare(args.a, args.b, args.seconds, args.block)


if __name__ == "__main__":
    raise SystemExit(main())
