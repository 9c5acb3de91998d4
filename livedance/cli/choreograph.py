"""``livedance choreograph``: a figure sequence for a song (thesis §6.3.1 scenarios)."""

from __future__ import annotations

import json

from livedance.cli import add_command
from livedance.cli.common import output_path


def register(sub):
    from livedance.learn.decode import SCENARIOS

    p = add_command(
        sub,
        "choreograph",
        help="choose dance figures for a song, on its beats and bars",
        example="livedance choreograph song.mp3 --scenario exchangeable --seed 3 -o dance.json",
        description=(
            "Track the song's beats, classify its style, then decode a figure sequence on the "
            "beat/bar lattice with one of the five scenarios of thesis §6.3.1: best (Viterbi), "
            "likely (coin flip between the two best partial paths), exchangeable (swap figures "
            "within exchangeable groups), acoustic (measure models only), transition (bigram "
            "only).\nWrites JSON {song, style, scenario, seed, figures: [{label, start_beat, "
            "n_beats, start_s, end_s}]}; beats are counted from the first tracked beat."
        ),
    )
    p.add_argument("song", help="audio file")
    p.add_argument("--model", help="model file (default: models/default.ldm)")
    p.add_argument("--scenario", choices=SCENARIOS, default="best", help="synthesis scenario")
    p.add_argument("--seed", type=int, default=0, help="random seed (likely/exchangeable/"
                                                       "transition)")
    p.add_argument("--style", help="force a style code (C, R, T, W) instead of classifying")
    p.add_argument("-o", "--output", help="output JSON (default: print to stdout)")
    p.add_argument("--force", action="store_true", help="overwrite the output file")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from livedance.cli.classify import load
    from livedance.errors import LivedanceError, atomic_write_bytes
    from livedance.learn.beatsource import track_beats, with_meter
    from livedance.learn.features import SR, song_features
    from livedance.learn.model import segments_to_json, song_matrix

    out = output_path(args.output, args.force) if args.output else None
    model = load(args.model)
    feats = song_features(args.song, ("cscc", "mfcc"), SR)
    from livedance.audio.io import load_audio

    y, sr = load_audio(args.song, sr=SR)
    beats, beat_in_bar = track_beats(y, sr)
    if args.style:
        if args.style not in model.style.styles_:
            raise LivedanceError(f"--style {args.style}: the model knows "
                                 f"{', '.join(model.style.styles_)}")
        style, conf = args.style, 1.0
    else:
        style, conf = model.classify(feats["mfcc"], beats, beat_in_bar)
    beat_in_bar = with_meter(beat_in_bar, model.meters.get(style, int(beat_in_bar.max())))
    X = song_matrix(feats["cscc"], model.config["pool"])
    segs = model.choreograph(X, beats, beat_in_bar, style, args.scenario, args.seed)
    if not segs:
        raise LivedanceError(f"{args.song}: too few beats to place a figure")
    from livedance.data.corpus import STYLES

    doc = {"song": str(args.song), "style": style, "style_name": STYLES.get(style, style),
           "style_confidence": round(conf, 3),
           "scenario": args.scenario, "seed": args.seed,
           "figures": segments_to_json(segs, beats)}
    text = json.dumps(doc, indent=1)
    if out:
        atomic_write_bytes(out, (text + "\n").encode())
        print(f"{out}: {len(segs)} figures, style {style}, scenario {args.scenario}")
    else:
        print(text)
    return 0
