"""``livedance choreograph``: a figure sequence for a song (thesis §6.3.1 scenarios)."""

from __future__ import annotations

import json

from livedance.cli import add_command
from livedance.cli.checks import check_distinct
from livedance.cli.classify import load
from livedance.cli.common import output_path
from livedance.errors import atomic_write_bytes, check_readable_file
from livedance.learn.decode import SCENARIOS
from livedance.learn.song import analyse_song, choreograph_song, choreography_document


def register(sub):
    p = add_command(
        sub,
        "choreograph",
        example="livedance choreograph song.mp3 --scenario exchangeable --seed 3 -o dance.json",
        description=(
            "Track the song's beats, classify its style, then decode a figure sequence on the "
            "beat/bar lattice with one of the five scenarios of thesis §6.3.1: best (Viterbi), "
            "likely (coin flip between the two best partial paths), exchangeable (swap figures "
            "within exchangeable groups), acoustic (measure models only), transition (bigram "
            "only).\nWrites JSON {song, style, scenario, seed, figures: [{label, start_beat, "
            "n_beats, start_s, end_s, motion, motion_source}]}; beats are counted from the "
            "first tracked beat; motion is captured, derived (from another figure's capture, "
            "one step on each beat) or none, and motion_source names the capture."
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
    check_distinct([("-o", args.output)], [("SONG", args.song), ("--model", args.model)])
    out = output_path(args.output, args.force) if args.output else None
    check_readable_file(args.song)
    model = load(args.model)
    song = analyse_song(args.song, model, args.style)
    figures = choreograph_song(song, model, args.scenario, args.seed)
    text = json.dumps(choreography_document(song, figures, args.scenario, args.seed), indent=1)
    if out:
        atomic_write_bytes(out, (text + "\n").encode())
        print(f"{out}: {len(figures)} figures, style {song.style}, scenario {args.scenario}")
    else:
        print(text)
    return 0
