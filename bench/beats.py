"""Benchmark beat and downbeat tracking against annotations, with peers measured in the same run.

    python bench/beats.py DIR [--ann ANN_DIR] [--json out.json] [--verbose] [--cues]
                          [--cv CV_DIR [--cv-offline CV_DIR] [--cv-bar CV_DIR]]

For every audio file ``<name>.flac|wav|mp3|ogg`` under DIR (recursively) with an annotation
``<name>.beats`` (``time_s<TAB>beat_in_bar``) next to it, or at the same relative path under
``--ann`` (e.g. ``choreonet/music/W/1.mp3`` ↔ ``choreonet/beats/W/1.beats``), runs

* livedance online (causal, fed 512-sample blocks at the file's rate) and offline (Viterbi),
  with the shipped learned activations or, with ``--cv``, the fold models of
  ``bench/beats_train.py --cv`` that never saw the piece (required for any figure on the
  shared data, which the shipped weights were trained on; ``--cv-bar`` gives the online
  tracker's delayed bar-line folds, ``bench/beats_train.py --bar --cv``); ``--cues`` adds
  both trackers with the hand-made cues (``activation=None``, the previous default);
* aubio ``tempo`` (online, window 1024 / hop 512 at 44.1 kHz, scaled to the file's rate)
  and librosa ``beat_track`` (offline);

and prints per system the mean mir_eval beat F-measure (±70 ms), CMLt, AMLt, downbeat
F-measure (systems that give downbeats), the share of pieces whose meter is right, and
× real time (audio seconds per second of processing, decoding excluded): "cpu" from the
process's CPU time (one core: BLAS threads are off), "wall" from the clock (inflated on a
loaded machine).  Beats and downbeats in the first 5 s are ignored, as in mir_eval's standard
evaluation.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

# one core: no BLAS / OpenMP thread pools (they only cost start-up time on small matrices)
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

AUDIO = (".flac", ".wav", ".mp3", ".ogg")


def _clock() -> np.ndarray:
    """(CPU seconds of this process, wall-clock seconds)."""
    return np.array([time.process_time(), time.perf_counter()])
BLOCK = 512


def find_pairs(d: Path, ann: Path | None) -> list[tuple[Path, Path]]:
    pairs = []
    for f in sorted(d.rglob("*")):
        if f.suffix.lower() not in AUDIO or not f.is_file():
            continue
        rel = f.relative_to(d).with_suffix(".beats")
        a = (ann / rel) if ann else f.with_suffix(".beats")
        if a.exists():
            pairs.append((f, a))
    return pairs


def ref_meter(bib: np.ndarray) -> int:
    down = np.nonzero(bib == 1)[0]
    if len(down) < 2:
        return int(bib.max()) if len(bib) else 0
    return int(np.bincount(np.diff(down)).argmax())


def run_livedance_online(y, sr, activation="default", bar="auto"):
    from livedance.audio.beats import OnlineBeatTracker

    tr = OnlineBeatTracker(sr, activation=activation, bar_activation=bar)
    t0 = _clock()
    for i in range(0, len(y), BLOCK):
        tr.process_online(y[i:i + BLOCK])
    tr.finish()
    el = _clock() - t0
    r = tr.result()
    return r.beats, r.downbeats, r.meter, el


def run_livedance_offline(y, sr, activation="default"):
    from livedance.audio.beats import OfflineBeatTracker

    tr = OfflineBeatTracker(sr, activation=activation)
    t0 = _clock()
    r = tr.process(y)
    el = _clock() - t0
    return r.beats, r.downbeats, r.meter, el


def run_aubio(y, sr):
    import aubio

    # aubio's defaults (1024/512) are meant for 44.1 kHz: keep the window ~23 ms at any rate
    hop = int(2 ** np.round(np.log2(512 * sr / 44100.0)))
    win = 2 * hop
    t0 = _clock()
    tempo = aubio.tempo("default", win, hop, int(sr))
    beats = []
    x = np.ascontiguousarray(y, dtype=np.float32)
    n = len(x) // hop
    for i in range(n):
        if tempo(x[i * hop:(i + 1) * hop]):
            beats.append(tempo.get_last_s())
    el = _clock() - t0
    return np.asarray(beats), None, None, el


def run_librosa(y, sr):
    import librosa

    t0 = _clock()
    _, beats = librosa.beat.beat_track(y=y.astype(np.float32), sr=sr, units="time")
    el = _clock() - t0
    return np.asarray(beats), None, None, el


SYSTEMS = {
    "livedance online": run_livedance_online,
    "aubio online": run_aubio,
    "livedance offline": run_livedance_offline,
    "librosa offline": run_librosa,
}
CUES = {  # the hand-made Gamma observation model (activation=None), for comparison
    "cues online": lambda y, sr, activation=None: run_livedance_online(y, sr, None),
    "cues offline": lambda y, sr, activation=None: run_livedance_offline(y, sr, None),
}


def scores(ref, refd, est, estd):
    import mir_eval

    r = mir_eval.beat.trim_beats(ref)
    e = mir_eval.beat.trim_beats(np.sort(est)) if len(est) else np.zeros(0)
    out = {"F": mir_eval.beat.f_measure(r, e)}
    if len(e) > 1 and len(r) > 1:
        _, cmlt, _, amlt = mir_eval.beat.continuity(r, e)
    else:
        cmlt = amlt = 0.0
    out["CMLt"], out["AMLt"] = cmlt, amlt
    if estd is not None:
        rd = mir_eval.beat.trim_beats(refd)
        ed = mir_eval.beat.trim_beats(np.sort(estd)) if len(estd) else np.zeros(0)
        out["downbeat F"] = mir_eval.beat.f_measure(rd, ed)
    return out


def main(argv=None) -> int:
    import warnings

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--ann", type=Path, help="annotation tree parallel to DIR")
    ap.add_argument("--json", type=Path, help="write per-file and mean results here")
    ap.add_argument("--verbose", action="store_true", help="print a line per file")
    ap.add_argument("--cv", type=Path, help="cross-validation: score every piece listed in "
                    "DIR/folds.json with DIR/fold<k>.npz, the activation trained without it "
                    "(bench/beats_train.py --cv K --cv-dir DIR)")
    ap.add_argument("--cv-offline", type=Path, help="as --cv, for the offline tracker's "
                    "look-ahead activation (bench/beats_train.py --offline --cv K ...)")
    ap.add_argument("--cv-bar", type=Path, help="as --cv, for the online tracker's delayed "
                    "bar-line activation (bench/beats_train.py --bar --cv K ...)")
    ap.add_argument("--cues", action="store_true",
                    help="also run livedance with the hand-made cues (no learned activation)")
    args = ap.parse_args(argv)
    systems = dict(SYSTEMS)
    if args.cues:
        systems = {**dict(list(SYSTEMS.items())[:1]), "cues online": CUES["cues online"],
                   **dict(list(SYSTEMS.items())[1:3]), "cues offline": CUES["cues offline"],
                   **dict(list(SYSTEMS.items())[3:])}
    folds = json.loads((args.cv / "folds.json").read_text()) if args.cv else {}
    n_cv = 0
    warnings.filterwarnings("ignore")
    from livedance.audio.io import load_audio

    pairs = find_pairs(args.dir, args.ann)
    if not pairs:
        print(f"no audio with .beats annotations under {args.dir}", file=sys.stderr)
        return 2
    per = {s: [] for s in systems}
    total = 0.0
    for f, a in pairs:
        ann = np.loadtxt(a, ndmin=2)
        ref, bib = ann[:, 0], ann[:, 1].astype(int)
        refd = ref[bib == 1]
        y, sr = load_audio(f, allow_truncated=True)  # a few mp3s end mid-frame
        dur = len(y) / sr
        total += dur
        line = [str(f.relative_to(args.dir))]
        acts = {"online": "default", "offline": "default", "bar": "auto"}
        for kind, d in (("online", args.cv), ("offline", args.cv_offline or args.cv),
                        ("bar", args.cv_bar)):
            if not d:
                continue
            k = folds.get(str(f.resolve()))
            if k is None:
                print(f"note: {f} is in no fold of {d}: shipped weights", file=sys.stderr)
            else:
                from livedance.audio.activation import BeatActivation

                acts[kind] = BeatActivation.load(d / f"fold{k}.npz")
                n_cv += kind == "online"
        for name, fn in systems.items():
            if name == "livedance online":
                est, estd, meter, el = fn(y, sr, acts["online"], acts["bar"])
            elif name.startswith("livedance"):
                est, estd, meter, el = fn(y, sr, acts["offline"])
            else:
                est, estd, meter, el = fn(y, sr)
            sc = scores(ref, refd, est, estd)
            sc["seconds"] = float(el[0])  # CPU time of this (single-threaded) process
            sc["wall seconds"] = float(el[1])
            sc["duration"] = dur
            if meter is not None:
                sc["meter"] = meter
                sc["meter ok"] = float(meter == ref_meter(bib))
            sc["file"] = line[0]
            per[name].append(sc)
            line.append(f"{name.split()[0][:4]}-{name.split()[1][:3]} F={sc['F']:.2f}"
                        + (f" D={sc['downbeat F']:.2f} m={meter}" if estd is not None else ""))
        if args.verbose:
            print("  ".join(line), flush=True)
    print(f"\n{len(pairs)} pieces, {total:.0f} s of audio, {args.dir}"
          + (f" vs {args.ann}" if args.ann else ""))
    if args.cv:
        print(f"livedance: learned activations cross-validated by piece ({n_cv} of {len(pairs)} "
              f"pieces scored by fold models that never saw them: online {args.cv}, offline "
              f"{args.cv_offline or args.cv}, bar lines "
              f"{args.cv_bar or 'SHIPPED (trained on these pieces: give --cv-bar)'})")
    hdr = f"{'system':20s} {'beat F':>7s} {'CMLt':>6s} {'AMLt':>6s} {'down F':>7s} " \
          f"{'meter ok':>9s} {'x RT (cpu)':>11s} {'x RT (wall)':>12s}"
    print(hdr)
    print("-" * len(hdr))
    summary = {}
    for name, rows in per.items():
        m = {k: float(np.mean([r[k] for r in rows])) for k in ("F", "CMLt", "AMLt")}
        if "downbeat F" in rows[0]:
            m["downbeat F"] = float(np.mean([r["downbeat F"] for r in rows]))
            m["meter ok"] = float(np.mean([r["meter ok"] for r in rows]))
        m["x real time"] = total / sum(r["seconds"] for r in rows)
        m["x real time wall"] = total / sum(r["wall seconds"] for r in rows)
        summary[name] = m
        d = f"{100 * m['downbeat F']:7.1f}" if "downbeat F" in m else f"{'-':>7s}"
        mo = f"{100 * m['meter ok']:8.0f}%" if "meter ok" in m else f"{'-':>9s}"
        print(f"{name:20s} {100 * m['F']:7.1f} {100 * m['CMLt']:6.1f} {100 * m['AMLt']:6.1f} "
              f"{d} {mo} {m['x real time']:11.0f} {m['x real time wall']:12.0f}")
    if args.json:
        args.json.write_text(json.dumps({"summary": summary, "per_file": per}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
