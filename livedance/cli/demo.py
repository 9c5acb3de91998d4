"""``livedance demo``: the main job on an embedded default (nothing is downloaded).

Synthesises a cha-cha-like tune with the package itself, then runs the whole chain on it with
the shipped model: beats, style, choreography, motion on the beat, and an MP4 of the avatar
dancing to the tune.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from livedance.audio.io import write_audio
from livedance.audio.synth import make_tune
from livedance.cli import add_command
from livedance.cli.checks import check_distinct
from livedance.cli.classify import load
from livedance.cli.common import fresh_path, output_path
from livedance.cli.render import parse_size
from livedance.errors import LivedanceError
from livedance.learn.song import analyse_song, choreograph_song, dance_song, with_style
from livedance.sinks.video import export_motion


def register(sub):
    p = add_command(
        sub,
        "demo",
        example="livedance demo            # writes ./livedance-demo.mp4",
        description=(
            "Synthesise a short dance tune with the package itself, track its beats, choose "
            "figures with the shipped model, generate their motion on the beat and render an "
            "MP4 of the avatar dancing to the tune (with the tune as audio).\n"
            "Never overwrites: picks livedance-demo-1.mp4 etc. if the name is taken, unless -o "
            "is given (then --force is needed to overwrite)."
        ),
    )
    p.add_argument("-o", "--output", help="output MP4 (default: ./livedance-demo.mp4)")
    p.add_argument("--model", help="model file (default: the shipped models/default.ldm)")
    p.add_argument("--bpm", type=float, default=122.0, help="tempo of the tune (122)")
    p.add_argument("--seconds", type=float, default=12.0, help="length of the clip (12)")
    p.add_argument("--seed", type=int, default=1, help="random seed (tune, figures, variation)")
    p.add_argument("--size", default="960x540", help="video size WxH (960x540)")
    p.add_argument("--force", action="store_true", help="overwrite the -o file if it exists")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    check_distinct([("-o", args.output)], [("--model", args.model)])
    if not 60 <= args.bpm <= 200:
        raise LivedanceError(f"--bpm {args.bpm:g}: choose a tempo between 60 and 200")
    if not 2 <= args.seconds <= 120:
        raise LivedanceError("--seconds must be between 2 and 120")
    out = output_path(args.output, args.force) if args.output else fresh_path(
        "livedance-demo", ".mp4")
    size = parse_size(args.size)
    t0 = time.time()
    model = load(args.model)
    bars = int(np.ceil((args.seconds + 4.0) * args.bpm / 60.0 / 4)) + 1
    tune = make_tune(bpm=args.bpm, meter=4, bars=bars, sr=22050, seed=args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        wav = Path(tmp) / "livedance-demo-tune.wav"
        write_audio(wav, tune.y, tune.sr)
        song = analyse_song(wav, model)
        style_note = f"style {song.style} ({song.confidence:.0%} confident"
        style_note += ": a synthetic tune is not much like the training music)" \
            if song.confidence < 0.5 else ")"
        if song.style not in {k.split("-")[0] for k in (model.dance.labels_ if model.dance
                                                        else [])}:
            style_note += ", dancing cha-cha (the model has no capture of that style)"
            song = with_style(song, model, "C")
        figures = choreograph_song(song, model, "best", args.seed)
        start = figures[0]["start_s"]
        motion = dance_song(song, model, figures, "mlpg", 0.5, args.seed, 60.0, start,
                            args.seconds)
        n_frames = export_motion(out, motion, model.skeleton(), song.beats, song.beat_in_bar,
                                 wav, size, args.force)
    tempo = 60.0 / np.median(np.diff(song.beats))
    print(f"demo: made a {args.bpm:g} BPM tune, tracked {len(song.beats)} beats "
          f"({tempo:.0f} BPM), {style_note}; {len(figures)} figures; "
          f"rendered {n_frames / 60.0:.1f} s in {time.time() - t0:.0f} s")
    print(f"demo: the video is {Path(out).resolve()}")
    return 0
