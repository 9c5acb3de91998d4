"""Train the learned beat/downbeat activation (livedance.audio.activation) from the shared data.

    python bench/beats_train.py [--data /work/shared/data] [--out WEIGHTS.npz] [--offline | --bar]
                                [--cv 5 --cv-dir DIR] [--folds 0,1] [--cache DIR] [--params JSON]

Three models: the causal beat activation (default), the offline tracker's look-ahead one
(``--offline``, +-1 s) and the online tracker's delayed bar-line one (``--bar``: causal, trained
to say at frame ``t`` whether frame ``t - 25`` was a beat or a downbeat).

Pieces: the GTZAN clips and the tutorial clips of ``DATA/beats`` (human beats and downbeats),
the ChoreoNet music against its *machine* annotations ``DATA/choreonet/beats``, and synthetic
audio from :mod:`livedance.audio.synth` (click tracks, with and without accents, and tunes in
3/4 and 4/4 at 60–200 BPM, some with silence first or noise mixed in), so the click-track
behaviour the tests expect is part of the training.  Onset frames are computed by the tracker's
own front end (``OnsetFeatures(sr, harm_window=20, bands=True)`` at the file's rate) and cached
under ``--cache``.  Every 8th real piece is held out for early stopping.

Without ``--cv`` the model is trained on everything and written to ``--out`` (the shipped
weights).  With ``--cv K --cv-dir DIR`` it writes ``DIR/fold{k}.npz`` for ``k < K`` — fold
``k`` holds out, of every real set, the pieces whose sorted index is ``k`` mod ``K`` (train on
the other folds, all other sets and the synthetic audio) — and ``DIR/folds.json`` mapping each
held-out audio file to its fold; ``bench/beats.py --cv DIR`` then scores every piece with the
model that never saw it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

HARM_WINDOW = 20  # the tracker's default (OnlineBeatTracker harm_window)
OFFLINE_LAGS = (-50, -35, -25, -18, -12, -8, -5, -3, -2, -1, 0, 1, 2, 3, 5, 8, 12, 18, 25, 35,
                50)  # +-1 s
# the online tracker's delayed bar-line model: at frame t it judges frame t - 25 (0.5 s ago),
# from 1 s before that frame to 0.5 s after it (a smaller network; the same base features as
# the causal model, so the tracker computes them once)
BAR_DELAY = 25
BAR_PARAMS = {"lags": [0, 2, 4, 8, 12, 16, 20, 23, 25, 27, 30, 35, 45, 60, 75], "group": 3,
              "hidden": [32, 16], "target_delay": BAR_DELAY}


def real_pieces(data: Path) -> dict[str, list[tuple[Path, Path]]]:
    """``{set name: [(audio, annotation), ...]}`` sorted by path."""
    sets: dict[str, list[tuple[Path, Path]]] = {}
    for name in ("gtzan", "tutorial"):
        d = data / "beats" / name
        sets[name] = [(f, f.with_suffix(".beats")) for f in sorted(d.glob("*.flac"))
                      if f.with_suffix(".beats").exists()]
    music, ann = data / "choreonet" / "music", data / "choreonet" / "beats"
    sets["choreonet"] = [(f, (ann / f.relative_to(music)).with_suffix(".beats"))
                         for f in sorted(music.rglob("*.mp3"))
                         if (ann / f.relative_to(music)).with_suffix(".beats").exists()]
    return {k: v for k, v in sets.items() if v}


def onset_frames(y: np.ndarray, sr: int) -> np.ndarray:
    from livedance.audio.onset import OnsetFeatures

    return OnsetFeatures(sr, harm_window=HARM_WINDOW, bands=True).process(y)


def load_real(audio: Path, ann: Path, cache: Path) -> tuple[np.ndarray, tuple]:
    from livedance.audio.io import load_audio

    st = audio.stat()
    key = hashlib.sha1(f"{audio.resolve()}|{st.st_size}|{st.st_mtime_ns}|v1".encode()).hexdigest()
    c = cache / f"{key[:16]}.npy"
    if c.exists():
        F = np.load(c, allow_pickle=False)
    else:
        y, sr = load_audio(audio, allow_truncated=True)
        F = onset_frames(y, sr)
        np.save(c, F)
    a = np.loadtxt(ann, ndmin=2)
    return F, (a[:, 0], a[:, 1].astype(int))


def synthetic(n: int = 40, seed: int = 0) -> list[tuple[np.ndarray, tuple]]:
    """Synthetic pieces with exact beats: click tracks and tunes (see module docstring)."""
    from livedance.audio.synth import click_track, make_tune

    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        bpm = float(np.exp(rng.uniform(np.log(60), np.log(200))))
        meter = int(rng.choice([3, 4]))
        sr = int(rng.choice([22050, 44100]))
        if i % 2 == 0:
            t = click_track(bpm, meter, duration=float(rng.uniform(12, 20)), sr=sr,
                            start=float(rng.choice([0.0, 0.0, 2.0])), accent=bool(i % 4 == 0))
        else:
            bars = max(6, int(bpm / 8))
            t = make_tune(bpm, meter, bars=bars, sr=sr, start=float(rng.choice([0.0, 0.0, 3.0])),
                          seed=int(rng.integers(1 << 30)))
        y = t.y.astype(np.float64)
        if i % 5 == 4:
            y = y + rng.uniform(0.01, 0.1) * rng.standard_normal(len(y))
        out.append((onset_frames(y.astype(np.float32), t.sr), (t.beats, t.beat_in_bar)))
    return out


def train(items: list[tuple[np.ndarray, tuple]], val: list[tuple[np.ndarray, tuple]],
          verbose: bool, params: dict | None = None):
    from livedance.audio.activation import BeatActivation

    model = BeatActivation(**(params or {}))
    model.fit([f for f, _ in items], [b for _, b in items],
              validation=([f for f, _ in val], [b for _, b in val]), verbose=verbose)
    return model


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=Path("/work/shared/data"))
    ap.add_argument("--out", type=Path,
                    default=ROOT / "livedance" / "audio" / "models" / "beat_activation.npz")
    ap.add_argument("--cv", type=int, default=0, help="number of folds (0: train on all)")
    ap.add_argument("--cv-dir", type=Path)
    ap.add_argument("--cache", type=Path, default=Path("/tmp/livedance_beat_onsets"))
    ap.add_argument("--synthetic", type=int, default=40)
    ap.add_argument("--folds", help="comma-separated subset of folds to train (default all)")
    ap.add_argument("--offline", action="store_true",
                    help="the offline tracker's model: also looks ahead (lags "
                         f"{OFFLINE_LAGS}); default --out ...beat_activation_offline.npz")
    ap.add_argument("--bar", action="store_true",
                    help="the online tracker's delayed bar-line model (causal, judges the frame "
                         f"{BAR_DELAY} frames back); default --out ...bar_activation.npz")
    ap.add_argument("--params", type=json.loads, default={},
                    help="BeatActivation hyper-parameters as JSON, e.g. '{\"epochs\": 12}'")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    if args.offline:
        args.params = {"lags": list(OFFLINE_LAGS), **args.params}
        if args.out == ap.get_default("out"):
            args.out = args.out.with_name("beat_activation_offline.npz")
    if args.bar:
        args.params = {**BAR_PARAMS, **args.params}
        if args.out == ap.get_default("out"):
            args.out = args.out.with_name("bar_activation.npz")
    if args.cv and not args.cv_dir:
        ap.error("--cv needs --cv-dir")
    args.cache.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    sets = real_pieces(args.data)
    if not sets:
        print(f"no annotated audio under {args.data}", file=sys.stderr)
        return 2
    real = []  # (set, index in set, path, frames, beats)
    for name, pairs in sets.items():
        for i, (f, a) in enumerate(pairs):
            F, b = load_real(f, a, args.cache)
            real.append((name, i, f, F, b))
    synth = synthetic(args.synthetic)
    n_frames = sum(len(r[3]) for r in real) + sum(len(s[0]) for s in synth)
    print(f"{len(real)} real pieces ({', '.join(f'{k} {len(v)}' for k, v in sets.items())}), "
          f"{len(synth)} synthetic, {n_frames} frames; features in "
          f"{time.perf_counter() - t0:.0f} s", flush=True)

    def split(test_fold: int | None, k: int):
        tr, va = [], []
        j = 0
        for _name, i, _f, F, b in real:
            if test_fold is not None and i % k == test_fold:
                continue
            (va if j % 8 == 7 else tr).append((F, b))
            j += 1
        return tr + synth, va

    if not args.cv:
        tr, va = split(None, 1)
        model = train(tr, va, args.verbose, args.params)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        model.save(args.out)
        print(f"wrote {args.out} ({args.out.stat().st_size} bytes); best validation loss "
              f"{min(model.history_):.4f} at epoch {int(np.argmin(model.history_)) + 1}; "
              f"{time.perf_counter() - t0:.0f} s")
        return 0
    args.cv_dir.mkdir(parents=True, exist_ok=True)
    folds = {str(f.resolve()): i % args.cv for _n, i, f, _F, _b in real}
    (args.cv_dir / "folds.json").write_text(json.dumps(folds, indent=1))
    todo = range(args.cv) if not args.folds else [int(v) for v in args.folds.split(",")]
    for k in todo:
        tr, va = split(k, args.cv)
        model = train(tr, va, args.verbose, args.params)
        out = args.cv_dir / f"fold{k}.npz"
        model.save(out)
        print(f"fold {k}: {len(tr)} training pieces, wrote {out}; best validation loss "
              f"{min(model.history_):.4f} at epoch {int(np.argmin(model.history_)) + 1}; "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
