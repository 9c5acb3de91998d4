"""``livedance classify``: the dance style of a song (MFCC HMM per style, thesis §5.2.1)."""

from __future__ import annotations

import sys
from pathlib import Path

from livedance.audio.io import load_audio
from livedance.audio.musicgate import MusicGate, beat_note
from livedance.cli import add_command
from livedance.data.corpus import STYLES
from livedance.errors import LivedanceError, check_readable_file, display_path
from livedance.learn.beatsource import track_beats
from livedance.learn.features import SR, compute_features
from livedance.learn.modelfile import default_model_path, load_model


def register(sub):
    p = add_command(
        sub,
        "classify",
        example="livedance classify song.mp3 --start 30 --duration 30",
        description=(
            "Classify a window of audio with one MFCC HMM per dance style, plus the tracked "
            "meter and tempo (--no-rhythm: MFCC only, as the thesis).  Prints the style and a "
            "confidence: the share of 2-s segments of the window whose own best style wins."
        ),
    )
    p.add_argument("song", help="audio file")
    p.add_argument("--model", help="model file (default: models/default.ldm)")
    p.add_argument("--start", type=float, default=0.0, help="window start in s (0)")
    p.add_argument("--duration", type=float, help="window length in s (default: to the end)")
    p.add_argument("--windows", type=float, metavar="S",
                   help="also classify consecutive windows of S seconds")
    p.add_argument("--no-rhythm", action="store_true",
                   help="MFCC only (the thesis' classifier): ignore the tracked meter and tempo")
    p.set_defaults(func=run)
    return p


def load(model_arg):
    """The model of ``--model``, or the default one (one-line error if there is none)."""
    path = model_arg or default_model_path()
    if model_arg is None and not Path(path).exists():
        raise LivedanceError(f"{display_path(path)}: no default model; train one with "
                             f"'livedance train CORPUS -o {path}' or pass --model")
    return load_model(path)


def run(args) -> int:
    if args.start < 0 or (args.duration is not None and args.duration <= 0):
        raise LivedanceError("--start must be >= 0 and --duration > 0")
    if args.windows is not None and args.windows <= 0:
        raise LivedanceError(f"--windows {args.windows:g}: must be a positive number of "
                             "seconds")
    check_readable_file(args.song)
    model = load(args.model)
    if args.windows is not None and args.windows < model.style.segment_s:
        raise LivedanceError(f"--windows {args.windows:g}: a window must be at least the "
                             f"model's {model.style.segment_s:g}-s segment")
    y, sr = load_audio(args.song, sr=SR, offset=args.start, duration=args.duration)
    mfcc = compute_features(y, sr, ("mfcc",))["mfcc"]
    if len(mfcc) < model.style.seg_frames * model.style.pool:
        raise LivedanceError(f"{args.song}: window too short to classify (needs at least "
                             f"{model.style.segment_s:g} s)")
    beats = bib = None
    no_pulse = False
    if model.style.rhythm_weight > 0 and not args.no_rhythm:
        try:
            beats, bib = track_beats(y, sr)
        except LivedanceError:  # no steady pulse: the timbre alone decides
            no_pulse = True
    st, conf, _ = model.style.predict(mfcc, beats, bib)
    print(f"{args.song}: {STYLES.get(st, st)} ({st}), confidence {conf:.2f}")
    note = beat_note(MusicGate(sr).process(y))
    if note:
        print(f"{display_path(args.song)}: note: {note}", file=sys.stderr)
    if no_pulse:
        print("  note: no steady beat found, so tempo and meter could not help")
    fam = model.style.familiarity(mfcc)
    if fam < 0.5:
        print(f"  note: only {100 * fam:.0f} % of it sounds like the dance music the model was "
              f"trained on, so the style is a guess")
    if args.windows:
        for t, wst, wc in model.style.predict_windows(mfcc, args.windows, beats, bib):
            print(f"  {args.start + t:7.1f} s  {STYLES.get(wst, wst):8s} {wc:.2f}")
    return 0
