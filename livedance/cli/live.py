"""``livedance live``: dance to the room's music (or a file played as live) in real time."""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_limits

from livedance.audio.live import LiveInput, ReplayAsLive
from livedance.cli import add_command
from livedance.cli.checks import check_distinct
from livedance.cli.classify import load
from livedance.cli.common import (
    OSC_HINT,
    add_dance_arguments,
    add_sink_arguments,
    check_sink_options,
    make_sinks,
)
from livedance.cli.play import report_sinks
from livedance.data.corpus import STYLES
from livedance.errors import LivedanceError, check_readable_file
from livedance.live.control import (
    ControlInbox,
    ControlServer,
    ShowStatus,
    parse_control_address,
)
from livedance.live.engine import SR, LiveEngine
from livedance.live.source import EngineSource
from livedance.sinks.link import LinkFollow
from livedance.sinks.player import AudioClock, InputClock, Player, WallClock
from livedance.sinks.status import StatusLine


def register(sub):
    p = add_command(
        sub,
        "live",
        help="dance live to a sound card input (or a file played as live), streaming the pose",
        example="livedance live --device pulse --osc 127.0.0.1:9000 --window",
        description=(
            "The streaming engine: audio blocks from the sound card (PortAudio; --device, see "
            "'livedance devices') or from SONG played as if live go through the online beat "
            "tracker, the features and the style classifier (first 8 s of each piece, then "
            "re-checked every --recheck s; or --style); a pause of --gap s ends the dance; each "
            "figure is decided a few beats before it starts, its motion generated on the "
            "beat grid and read on the dance clock, and every output frame goes to the sinks "
            "(--osc, --vmc, --bvh, --window, --resolume, --midi, --link, --events, as "
            "'livedance play'); --link-follow dances on an Ableton Link session's beats "
            "instead, and --control takes show-control OSC (docs/sinks.md).  With SONG the song is "
            "heard through the sound card (unless --no-audio) and the analysis reads "
            "--read-ahead seconds ahead of it; several SONGs make a set, played one after the "
            "other with --pause s of silence between.  From a sound card the frames follow the "
            "room by the input latency PortAudio reports (the ADC time of each block) and the "
            "OSC beats are predicted onto the room's time; --latency-offset adds what it "
            "cannot see.  Ctrl-C stops cleanly."
        ),
    )
    p.add_argument("song", nargs="*",
                   help="audio file(s) played as live, one after the other with --pause s of "
                        "silence between them (default: the live input)")
    p.add_argument("--pause", type=float, default=3.0,
                   help="seconds of silence between two songs (3)")
    p.add_argument("--device", help="audio input device (index or part of its name)")
    p.add_argument("--output-device", help="audio output device for SONG")
    add_dance_arguments(p)
    p.add_argument("--read-ahead", type=float,
                   help="seconds the analysis runs ahead of the output (SONG only; 4)")
    add_sink_arguments(p, live=True)
    p.add_argument("--no-audio", action="store_true", help="SONG: do not play it (wall clock)")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--fps", type=float, default=60.0, help="output frame rate (60)")
    p.add_argument("--block", type=int,
                   help="audio block size in samples (512 for a live input: 23 ms; 2048 for "
                        "SONG, which is read ahead anyway: a quarter of the per-block cost)")
    p.add_argument("--quiet", action="store_true",
                   help="no status line on stderr (tempo, beat, figure, style; events)")
    p.add_argument("--silence-db", type=float, default=-50.0,
                   help="level (dBFS RMS) below which the input counts as silence (-50)")
    p.add_argument("--gap", type=float, default=2.0,
                   help="seconds of silence that end a piece: the dancer steps to rest, and "
                        "the next music is classified and counted afresh (2)")
    p.add_argument("--style-seconds", type=float, default=8.0,
                   help="seconds of each piece heard before its style is decided (8; longer "
                        "is right more often, see docs/live.md)")
    p.add_argument("--recheck", type=float, default=16.0,
                   help="re-classify the style every this many seconds; two confident "
                        "(>= 0.8) votes for another style change the dance (16; 0 = never)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """``livedance live``, with one BLAS thread: the engine's matrices are small, and on a
    two-core machine OpenBLAS's own thread busy-waits between its calls (measured over 30 s
    at 512-sample blocks without ``OPENBLAS_NUM_THREADS=1``: that thread 36 % of a core, the
    whole process 64 %, against 12.8 % with one thread; docs/live.md)."""
    with threadpool_limits(limits=1, user_api="blas"):
        return dance_live(args)


def dance_live(args) -> int:
    """The body of :func:`run` (``args``: the parsed ``livedance live`` options)."""
    if args.duration is not None and args.duration <= 0:
        raise LivedanceError("--duration must be > 0")
    if not 10 <= args.fps <= 240:
        raise LivedanceError("--fps must be between 10 and 240")
    if args.variation < 0:
        raise LivedanceError("--variation must be >= 0")
    if not 0.0 <= args.pause <= 60.0:
        raise LivedanceError("--pause must be between 0 and 60 s")
    if args.block is None:
        args.block = 2048 if args.song else 512
    if not 64 <= args.block <= 16384:
        raise LivedanceError("--block must be between 64 and 16384 samples")
    if args.gap < 1.0:
        raise LivedanceError("--gap must be >= 1 s")
    if not 2.0 <= args.style_seconds <= 60.0:
        raise LivedanceError("--style-seconds must be between 2 and 60")
    if args.recheck < 0:
        raise LivedanceError("--recheck must be >= 0 s")
    if not -120.0 <= args.silence_db <= 0.0:
        raise LivedanceError("--silence-db must be between -120 and 0 dBFS")
    if args.read_ahead is not None and (args.read_ahead < 0 or not args.song):
        raise LivedanceError("--read-ahead must be >= 0 and needs SONG (a room cannot be "
                             "heard ahead)")
    offset = check_sink_options(args)["latency"]
    control = parse_control_address(args.control) if args.control is not None else None
    prefix = args.osc_prefix
    check_distinct([("--bvh", args.bvh), ("--events", args.events)],
                   [("SONG", s) for s in args.song] + [("--model", args.model)])
    for song in args.song:
        check_readable_file(song)
    model = load(args.model)
    if model.dance is None:
        raise LivedanceError(f"{args.model or 'the model'}: has no motion models (H^d)")
    if args.style and args.style not in model.style.styles_:
        raise LivedanceError(f"--style {args.style}: the model knows "
                             f"{', '.join(model.style.styles_)}")
    read_ahead = (4.0 if args.read_ahead is None else args.read_ahead) if args.song else 0.0
    engine = LiveEngine(model, fps=args.fps, style=args.style, scenario=args.scenario,
                        seed=args.seed, read_ahead=read_ahead, method=args.method,
                        variation=args.variation, threaded=True,
                        recheck_seconds=args.recheck, silence_db=args.silence_db,
                        style_seconds=args.style_seconds,
                        gap_seconds=args.gap)
    src_name = ", ".join(args.song) if args.song else f"live input {args.device or '(default)'}"
    sinks = make_sinks(args, engine.skeleton, args.fps, source=src_name,
                       motions=set(model.motions()), position="section",
                       read_ahead=read_ahead)
    follow = next((s for s in sinks if isinstance(s, LinkFollow)), None)
    server = None
    if control is not None:
        status = ShowStatus(engine)
        sinks.append(status)
        inbox = ControlInbox()
        server = ControlServer(*control, inbox, styles=model.style.styles_,
                               state=status.snapshot)
        engine.attach_control(inbox, follow)
    elif follow is not None:
        engine.attach_control(None, follow)
    if not args.quiet:
        sinks.append(StatusLine())
    if args.song:
        src = ReplayAsLive(args.song, SR, args.block, realtime=False, pause=args.pause)
        blocks = src.blocks(duration=args.duration)
        names = args.song[0] if len(args.song) == 1 else \
            f"{len(args.song)} songs ({args.pause:g} s between)"
        what = f"{names} (played as live, {read_ahead:g} s read-ahead)"
        # --latency-offset: the clock reads the offset ahead, so every frame (its beats too)
        # goes out that much before it is heard
        if args.no_audio:
            clock = WallClock(offset)
        else:
            dev = args.output_device
            dev = int(dev) if dev and dev.isdigit() else dev
            y, sr = src.audio(duration=args.duration)
            clock = AudioClock(y, sr, offset, device=dev)
    else:
        dev = int(args.device) if args.device and args.device.isdigit() else args.device
        src = LiveInput(dev, SR, args.block)
        src.start()
        blocks = src.blocks(duration=args.duration)
        what = f"live input {args.device or '(default)'}"
        # the frames follow the room by the input's latency (the ADC time of each block) and a
        # block's analysis; their wall times, and so the beats, are the room's
        clock = InputClock(src.timeline, offset=offset, margin=args.block / SR)
    source = EngineSource(engine, blocks)
    print(f"livedance live: {what} → {', '.join(s.describe() for s in sinks) or 'no sink'}; "
          f"style {args.style or f'from the first {args.style_seconds:g} s'}, "
          f"{args.fps:g} fps", flush=True)
    if args.osc:
        print("OSC: " + OSC_HINT.format(p=prefix, n=engine.skeleton.n_dof), flush=True)
    moving = model.motions()
    still = [st for st in model.style.styles_
             if 2 * sum(lab in moving for lab in model.style_labels(st))
             < len(model.style_labels(st))]
    if still:
        names = ", ".join(f"{st} ({STYLES.get(st, '?')})" for st in still)
        print(f"note: the model has no motion capture for most {names} figures: "
              "the dancer stands still to that music", flush=True)
    if server is not None:
        host, port = server.address[:2]
        print(f"control: OSC on {host}:{port} (/livedance/style, freeze, rest, variation, "
              "scenario, tap, ping)" + ("; listening beyond this machine: anyone who can "
                                       "reach it on that port can steer the dancer"
                                       if server.exposed else ""), flush=True)
        server.start()
    try:
        source.frame(0)  # prime: the first analysis burst (read-ahead) before the clock runs
        st = Player(source, sinks, clock).run()
    finally:
        if server is not None:
            server.stop()
        src.stop()
        engine.close()
    if isinstance(clock, InputClock):
        tl = src.timeline
        print(f"input: {tl.latency() * 1000:.0f} ms from the converter to the callback "
              f"(median, p95 {tl.latency(95) * 1000:.0f} ms; "
              + ("reported by PortAudio" if tl.reported else "PortAudio reports no ADC time: "
                 "assumed one block") + f"; nominal {src.latency * 1000:.0f} ms)"
              + (f", {offset * 1000:+g} ms offset" if offset else "")
              + f"; frames sent {clock.lag * 1000:.0f} ms after the room heard them, beats "
              f"predicted onto the room's time; {src.dropped} blocks dropped")
    if source.costs:
        print(f"per block: {source.cost(50) * 1000:.1f} ms median, "
              f"{source.cost(99) * 1000:.1f} ms p99 of its {source.block_seconds * 1000:.1f} ms")
    figs = engine.state.figures
    def recent_bpm(b: np.ndarray) -> float:
        return 60.0 / float(np.median(np.diff(b[-16:]))) if len(b) > 2 else float("nan")

    bpm = recent_bpm(engine.danced.log.t)  # the beats danced (docs/live.md, the tempo octave)
    how = {"end": "", "interrupted": " (interrupted)", "sink": "", "audio": " (audio ended)",
           "stop": " (stopped)"}[st.stopped]
    tempo = f"{bpm:.0f} BPM" if np.isfinite(bpm) else "no steady beat"
    if engine.danced.stride == 2 and np.isfinite(bpm):
        tempo += f" (half the tracked {recent_bpm(engine.beats):.0f})"
    print(f"danced {st.span_frames / args.fps:.1f} s{how}: style {engine.style or '-'}, {tempo}, "
          f"{len(engine.beats)} beats, {len(figs)} figures ("
          + " ".join(g.label for g in figs[:12]) + (" …" if len(figs) > 12 else "")
          + f"); {st.sent} frames sent, {st.dropped} dropped")
    if len(engine.sections) > 1 or len(engine.state.switches) > 1:
        print(f"{len(engine.sections)} pieces (pauses of {args.gap:g} s or more), styles: "
              + ", ".join(f"{st_} from {t:.0f} s" for t, st_ in engine.state.switches))
    if server is not None:
        c = server.counts
        print(f"control: {c.accepted} commands applied, {c.bad} bad, {c.unknown} unknown "
              f"address, {c.malformed} not OSC, {c.flood} over the rate limit, {c.pings} pings")
    return report_sinks(sinks, st, args.fps)
