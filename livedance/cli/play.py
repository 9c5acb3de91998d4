"""``livedance play``: choreograph a song, then dance it in real time to OSC, VMC, BVH, a window."""

from __future__ import annotations

import sys

import numpy as np

from livedance.audio.io import load_audio
from livedance.cli import add_command
from livedance.cli.checks import check_distinct
from livedance.cli.classify import load
from livedance.cli.common import (
    OSC_HINT,
    add_dance_arguments,
    add_sink_arguments,
    check_motion_args,
    check_sink_options,
    make_sinks,
)
from livedance.cli.render import song_dance
from livedance.data.corpus import label_key
from livedance.errors import check_readable_file
from livedance.frames import Event, MotionSource
from livedance.sinks.eventlog import EventLog
from livedance.sinks.player import AudioClock, Player, WallClock, send_failures


def register(sub):
    p = add_command(
        sub,
        "play",
        help="dance a song in real time: stream the pose over OSC/VMC, record BVH, show it",
        example="livedance play song.mp3 --osc 127.0.0.1:9000 --vmc 127.0.0.1:39539 --window",
        description=(
            "Choreograph the song like 'render' (beats, style, figures, motion on the beat), "
            "then play it: the song through the sound card (PortAudio) and, at every output "
            "frame, the pose to each sink given — OSC bundles (--osc), the VMC protocol for "
            "VSeeFace/Warudo/VNyan (--vmc), a BVH take (--bvh), the mannequin window "
            "(--window).  The clock follows the audio playback, so the dance stays on the "
            "beat; when the machine is late, frames are dropped rather than drifting.  "
            "Ctrl-C stops cleanly (a BVH take keeps what was played)."
        ),
    )
    p.add_argument("song", help="audio file (mp3, wav, flac, ogg)")
    add_dance_arguments(p)
    add_sink_arguments(p, "record the played motion as BVH")
    p.add_argument("--no-audio", action="store_true",
                   help="do not play the song; run on the wall clock")
    p.add_argument("--device", help="audio output device (index or part of its name)")
    p.add_argument("--start", type=float, default=0.0, help="start in the song (s)")
    p.add_argument("--duration", type=float, help="length to play (s; default: to the end)")
    p.add_argument("--fps", type=float, default=60.0, help="output frame rate (60)")
    p.set_defaults(func=run)
    return p


def report_sinks(sinks, st, fps: float) -> int:
    """After a show: failed sends per sink, the recordings written, the sinks that could not
    close.  Returns the exit code (2 when an output was lost)."""
    for s in sinks:
        ok, bad, err = send_failures(s)
        if bad and not getattr(s, "every_frame", False):
            print(f"{s.describe()}: {bad} of {ok + bad} sends failed ({err})")
    for s in sinks:
        if getattr(s, "every_frame", False) and getattr(s, "done", True) and \
                s.path.exists() and not any(str(s.path) in f for f in st.failures):
            print(f"{s.path}: {s.frames} frames at {fps:g} fps")
        elif isinstance(s, EventLog):
            print(f"{s.path}: {s.lines} events")
    for f in st.failures:
        print(f"livedance: error: {f}", file=sys.stderr)
    return 2 if st.failures else 0


def run(args) -> int:
    check_motion_args(args, 240)
    offset = check_sink_options(args)["latency"]
    check_distinct([("--bvh", args.bvh), ("--events", args.events)],
                   [("SONG", args.song), ("--model", args.model)])
    check_readable_file(args.song)
    model = load(args.model)
    sk = model.skeleton()
    sinks = make_sinks(args, sk, args.fps, source=args.song, motions=set(model.motions()))
    if not sinks:
        print("livedance play: no sink given (--osc, --vmc, --bvh, --window, --resolume, "
              "--midi, --link, --events): playing the clock only")
    prefix = args.osc_prefix
    song, figures, motion = song_dance(args, model)
    for s in sinks:  # the song's style and figures were decided before playing
        if isinstance(s, EventLog):
            s.decided = [Event("style", float(args.start), {
                "section": 0, "style": song.style, "confidence": float(song.confidence),
                "verdict": "first", "danced": song.style, "votes": 0})]
            s.decided += [Event("figure", float(g["start_s"]), {
                "label": label_key(g["label"], song.style), "start_beat": int(g["start_beat"]),
                "n_beats": int(g["n_beats"]), "decided_at": None, "style": song.style,
                "dance": 0}) for g in figures]
    source = MotionSource.from_song(motion, song, model)
    t_end = motion.t0 + len(motion.angles) / motion.fps
    # --latency-offset: the clock reads the offset ahead, so every frame (its beats too) goes
    # out that much before it is heard
    if args.no_audio:
        clock = WallClock(args.start + offset)
    else:
        device = int(args.device) if args.device and args.device.isdigit() else args.device
        y, sr = load_audio(args.song, sr=None, offset=args.start, duration=t_end - args.start)
        clock = AudioClock(y, sr, args.start + offset, device=device)
    n = len(motion.angles)
    print(f"{args.song}: style {song.style} ({song.confidence:.0%}), "
          f"{60.0 / np.median(np.diff(song.beats)):.0f} BPM, {len(figures)} figures; playing "
          f"{n} frames ({n / motion.fps:.1f} s from {motion.t0:.1f} s) at {args.fps:g} fps"
          f"{'' if args.no_audio else ' with the audio'} → "
          f"{', '.join(s.describe() for s in sinks) or 'no sink'}", flush=True)
    if args.osc:
        print("OSC: " + OSC_HINT.format(p=prefix, n=sk.n_dof), flush=True)
    player = Player(source, sinks, clock)
    st = player.run()
    how = {"end": "", "interrupted": " (interrupted)", "sink": " (window closed)",
           "audio": " (audio ended)", "stop": " (stopped)"}[st.stopped]
    print(f"played {st.sent} frames in {st.seconds:.1f} s, {st.dropped} dropped, "
          f"at most {st.max_late * 1000:.0f} ms late{how}")
    return report_sinks(sinks, st, args.fps)
