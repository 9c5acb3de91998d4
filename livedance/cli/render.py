"""``livedance render``: a song → choreography → motion on the beat → an MP4 with the song."""

from __future__ import annotations

import json

import numpy as np

from livedance.cli import add_command
from livedance.cli.checks import check_distinct
from livedance.cli.classify import load
from livedance.cli.common import add_dance_arguments, check_motion_args, output_path
from livedance.errors import LivedanceError, atomic_write_bytes, check_readable_file
from livedance.learn.song import analyse_song, choreograph_song, choreography_document, dance_song
from livedance.motion.bvh import write_bvh
from livedance.sinks.video import export_motion


def register(sub):
    p = add_command(
        sub,
        "render",
        example="livedance render song.mp3 -o dance.mp4 --scenario likely --seed 2 "
                "--start 30 --duration 20",
        description=(
            "Track the song's beats, classify its style, choose figures (thesis §6.3.1 "
            "scenarios), generate their motion from the dance-figure HMMs on the music's beats "
            "(MLPG by default, or the thesis' sampler) and render the mannequin dancing, with "
            "the song as the audio track and a caption of the figure and beat."
        ),
    )
    p.add_argument("song", help="audio file (mp3, wav, flac, ogg)")
    p.add_argument("-o", "--output", required=True, help="output .mp4")
    add_dance_arguments(p)
    p.add_argument("--start", type=float, default=0.0, help="start of the clip in the song (s)")
    p.add_argument("--duration", type=float, help="length of the clip (s; default: to the end)")
    p.add_argument("--fps", type=float, default=60.0, help="video frame rate (60)")
    p.add_argument("--size", default="960x540",
                   help="video size WxH (960x540: exports faster than real time here; 1280x720 "
                        "renders at 0.7-0.8x real time on 2 cores)")
    p.add_argument("--no-caption", action="store_true", help="no figure/beat caption")
    p.add_argument("--bvh", help="also write the motion as BVH")
    p.add_argument("--json", dest="json_out", help="also write the choreography as JSON")
    p.add_argument("--force", action="store_true", help="overwrite output files")
    p.set_defaults(func=run)
    return p


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise LivedanceError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
    if not (64 <= w <= 7680 and 64 <= h <= 4320) or w % 2 or h % 2:
        raise LivedanceError(f"--size {text}: width and height must be even, 64..7680 x 64..4320")
    return w, h


def song_dance(args, model):
    """``args.song`` analysed, choreographed and danced as the options say (``style``,
    ``scenario``, ``seed``, ``method``, ``variation``, ``fps``, ``start``, ``duration``):
    ``(SongAnalysis, figure rows, Motion)``."""
    song = analyse_song(args.song, model, args.style)
    if args.start >= song.duration:
        raise LivedanceError(f"--start {args.start:g}: the song is {song.duration:.1f} s long")
    figures = choreograph_song(song, model, args.scenario, args.seed)
    motion = dance_song(song, model, figures, args.method, args.variation, args.seed,
                        args.fps, args.start, args.duration)
    return song, figures, motion


def run(args) -> int:
    size = parse_size(args.size)
    check_motion_args(args, 120)
    check_distinct([("-o", args.output), ("--bvh", args.bvh), ("--json", args.json_out)],
                   [("SONG", args.song), ("--model", args.model)])
    out = output_path(args.output, args.force)
    if out.suffix.lower() != ".mp4":
        raise LivedanceError(f"{out}: the video is written as MP4; name it .mp4")
    bvh = output_path(args.bvh, args.force) if args.bvh else None
    js = output_path(args.json_out, args.force) if args.json_out else None
    check_readable_file(args.song)
    model = load(args.model)
    song, figures, motion = song_dance(args, model)
    print(f"{args.song}: style {song.style} ({song.confidence:.0%}), "
          f"{60.0 / np.median(np.diff(song.beats)):.0f} BPM, {len(figures)} figures; "
          f"rendering {len(motion.angles)} frames ({len(motion.angles) / args.fps:.1f} s "
          f"from {motion.t0:.1f} s)")
    n = export_motion(out, motion, model.skeleton(), song.beats, song.beat_in_bar, args.song,
                      size, args.force, caption=not args.no_caption, progress=True)
    print(f"{out}: {n} frames, {n / args.fps:.1f} s, H.264 with the song's audio")
    if bvh:
        write_bvh(bvh, model.skeleton(), motion.angles, args.fps)
        print(f"{bvh}: motion as BVH ({len(motion.angles)} frames at {args.fps:g} fps)")
    if js:
        doc = choreography_document(song, figures, args.scenario, args.seed)
        atomic_write_bytes(js, (json.dumps(doc, indent=1) + "\n").encode())
        print(f"{js}: choreography")
    return 0
