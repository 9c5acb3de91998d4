"""``livedance play``: choreograph a song, then dance it in real time to OSC, VMC, BVH, a window."""

from __future__ import annotations

import ipaddress
import sys

import numpy as np

from livedance.audio.io import load_audio
from livedance.cli import add_command
from livedance.cli.checks import check_distinct
from livedance.cli.classify import load
from livedance.cli.common import add_dance_arguments, add_sink_arguments, check_motion_args
from livedance.cli.render import song_dance
from livedance.errors import check_readable_file
from livedance.frames import MotionSource
from livedance.sinks.base import parse_host_port
from livedance.sinks.bvhstream import BvhRecorder
from livedance.sinks.osc import OscSink, check_prefix
from livedance.sinks.player import AudioClock, Player, WallClock, send_failures
from livedance.sinks.vmc import VmcSink

OSC_HINT = ("{p}/frame i:index f:time f:beat f:bar_phase | {p}/pose {n}f | "
            "{p}/joint/<Name> f:x y z qw qx qy qz | {p}/beat i:beat i:beat_in_bar i:meter "
            "f:bpm f:time | {p}/figure s:figure s:style  (docs/sinks.md)")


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


def _vmc_destination(v: str) -> str:
    """``--vmc HOST[:PORT]`` with the default port added (a bare IPv6 address in brackets)."""
    try:
        ip = ipaddress.ip_address(v.strip())
    except ValueError:
        return v if ":" in v.lstrip("[").split("]")[-1] else f"{v}:39539"
    return f"[{ip}]:39539" if ip.version == 6 else f"{ip}:39539"


def parse_sinks(args) -> tuple[list[tuple[str, int]], list[tuple[str, int]]]:
    """Validated ``--osc`` and ``--vmc`` destinations (one-line errors)."""
    osc = [parse_host_port(v, "--osc") for v in args.osc]
    vmc = [parse_host_port(_vmc_destination(v), "--vmc") for v in args.vmc]
    return osc, vmc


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
    for f in st.failures:
        print(f"livedance: error: {f}", file=sys.stderr)
    return 2 if st.failures else 0


def run(args) -> int:
    check_motion_args(args, 240)
    osc, vmc = parse_sinks(args)
    prefix = check_prefix(args.osc_prefix)
    check_distinct([("--bvh", args.bvh)], [("SONG", args.song), ("--model", args.model)])
    check_readable_file(args.song)
    if not (osc or vmc or args.bvh or args.window):
        print("livedance play: no sink given (--osc, --vmc, --bvh, --window): playing the "
              "clock only")
    model = load(args.model)
    sk = model.skeleton()
    sinks = _make_sinks(args, osc, vmc, prefix, sk)
    song, figures, motion = song_dance(args, model)
    source = MotionSource.from_song(motion, song, model)
    t_end = motion.t0 + len(motion.angles) / motion.fps
    if args.no_audio:
        clock = WallClock(args.start)
    else:
        device = int(args.device) if args.device and args.device.isdigit() else args.device
        y, sr = load_audio(args.song, sr=None, offset=args.start, duration=t_end - args.start)
        clock = AudioClock(y, sr, args.start, device=device)
    n = len(motion.angles)
    print(f"{args.song}: style {song.style} ({song.confidence:.0%}), "
          f"{60.0 / np.median(np.diff(song.beats)):.0f} BPM, {len(figures)} figures; playing "
          f"{n} frames ({n / motion.fps:.1f} s from {motion.t0:.1f} s) at {args.fps:g} fps"
          f"{'' if args.no_audio else ' with the audio'} → "
          f"{', '.join(s.describe() for s in sinks) or 'no sink'}", flush=True)
    if osc:
        print("OSC: " + OSC_HINT.format(p=prefix, n=sk.n_dof), flush=True)
    player = Player(source, sinks, clock)
    st = player.run()
    how = {"end": "", "interrupted": " (interrupted)", "sink": " (window closed)",
           "audio": " (audio ended)", "stop": " (stopped)"}[st.stopped]
    print(f"played {st.sent} frames in {st.seconds:.1f} s, {st.dropped} dropped, "
          f"at most {st.max_late * 1000:.0f} ms late{how}")
    return report_sinks(sinks, st, args.fps)


def _make_sinks(args, osc, vmc, prefix, sk) -> list:
    sinks: list = [OscSink(h, p, prefix, skeleton=sk) for h, p in osc]
    sinks += [VmcSink(h, p, skeleton=sk) for h, p in vmc]
    if args.bvh:
        sinks.append(BvhRecorder(args.bvh, sk, args.fps, force=args.force))
    if args.window:
        from livedance.sinks.window import WindowSink  # pygame: heavy, only for --window

        sinks.append(WindowSink(sk))
    return sinks
