"""Helpers shared by the sub-commands: output paths, plotting backend, progress."""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path

from livedance.errors import LivedanceError, check_output_path
from livedance.learn.decode import SCENARIOS
from livedance.sinks.base import parse_host_port
from livedance.sinks.bvhstream import BvhRecorder
from livedance.sinks.eventlog import EventLog
from livedance.sinks.osc import OscSink, check_prefix
from livedance.sinks.resolume import ResolumeSink
from livedance.sinks.vmc import VmcSink


def output_path(path: str | os.PathLike, force: bool) -> Path:
    """Validate an output file name (refuses to overwrite without ``--force``)."""
    return check_output_path(path, force=force)


def fresh_path(stem: str, suffix: str, directory: str | os.PathLike = ".") -> Path:
    """``stem.suffix`` in ``directory``, or ``stem-1.suffix``, ``stem-2.suffix``… if taken."""
    d = Path(directory)
    p = d / f"{stem}{suffix}"
    i = 1
    while p.exists():
        p = d / f"{stem}-{i}{suffix}"
        i += 1
    return p


def plots_dir(arg: str | None) -> Path | None:
    """``--plots DIR``: the directory (created), or ``None``; refuses a path that is a file."""
    if not arg:
        return None
    d = Path(arg)
    if d.exists() and not d.is_dir():
        raise LivedanceError(f"{d}: exists and is not a directory")
    d.mkdir(parents=True, exist_ok=True)
    return d


OSC_HINT = ("{p}/frame i:index f:time f:beat f:bar_phase | {p}/pose {n}f | "
            "{p}/joint/<Name> f:x y z qw qx qy qz | {p}/beat i:beat i:beat_in_bar i:meter "
            "f:bpm f:time | {p}/figure s:figure s:style  (docs/sinks.md)")


def add_sink_arguments(p, bvh_help: str = "record the motion as BVH", live: bool = False) -> None:
    """The streaming sinks' options shared by ``play`` and ``live``: ``--osc`` (repeatable),
    ``--osc-prefix``, ``--osc-ahead``, ``--latency-offset``, ``--vmc`` (repeatable),
    ``--resolume`` (repeatable), ``--midi``, ``--link``, ``--events``, ``--bvh``, ``--force``,
    ``--window``; with ``live`` also ``--link-follow`` and ``--control``."""
    p.add_argument("--osc", action="append", metavar="HOST:PORT", default=[],
                   help="send OSC bundles to HOST:PORT (repeatable)")
    p.add_argument("--osc-prefix", default="/livedance", help="OSC address prefix (/livedance)")
    p.add_argument("--osc-ahead", type=float, default=0.0, metavar="MS",
                   help="send each OSC beat this many ms early in its own bundle, time-tagged "
                        "with the beat's wall-clock time, with P/beat/next (0: off)")
    p.add_argument("--latency-offset", type=float, default=0.0, metavar="MS",
                   help="the room hears the music MS ms before what PortAudio reports (a "
                        "microphone across the hall: ~3 ms per metre; a receiver's own delay): "
                        "beats and time tags go out MS earlier, negative MS later (0; "
                        "-1000..1000; docs/live.md)")
    p.add_argument("--vmc", action="append", metavar="HOST[:PORT]", default=[],
                   help="send the VMC protocol to HOST:PORT (port 39539 if omitted; repeatable)")
    p.add_argument("--resolume", action="append", metavar="HOST:PORT", default=[],
                   help="drive Resolume's tempo controller over OSC (its OSC input, usually "
                        "port 7000): tempo on the beats, resync on the downbeats")
    p.add_argument("--midi", metavar="NAME",
                   help="MIDI clock (24 per beat, start/stop, song position) on a new virtual "
                        "MIDI output port NAME (ALSA sequencer)")
    p.add_argument("--link", action="store_true",
                   help="join the Ableton Link session and lead it with the tracked tempo and "
                        "bar phase (quantum = the meter)")
    if live:
        p.add_argument("--link-follow", action="store_true",
                       help="join the Ableton Link session and dance on its tempo and bar "
                            "lines instead of the tracked beats (when DJ software leads)")
        p.add_argument("--control", metavar="[HOST:]PORT",
                       help="listen for show-control OSC (style, freeze, rest, variation, "
                            "scenario, tap, ping) on UDP PORT of 127.0.0.1, or of HOST if "
                            "given (0.0.0.0: every interface, see docs/sinks.md)")
    p.add_argument("--events", metavar="FILE.jsonl",
                   help="log every event (beats, figures, styles, sections, drops) as JSON "
                        "lines, flushed as they happen ('livedance events summary FILE')")
    p.add_argument("--bvh", help=bvh_help)
    p.add_argument("--force", action="store_true", help="overwrite the BVH file / event log")
    p.add_argument("--window", action="store_true", help="show the mannequin in a window")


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


def check_sink_options(args) -> dict:
    """Every sink option checked (one-line errors, before any work): the parsed ``osc``,
    ``vmc`` and ``resolume`` destinations, the OSC ``prefix``, ``ahead`` (s), ``follow`` and
    ``latency`` (``--latency-offset``, s)."""
    osc, vmc = parse_sinks(args)
    prefix = check_prefix(args.osc_prefix)
    ahead = float(args.osc_ahead)
    if not 0.0 <= ahead <= 2000.0:
        raise LivedanceError(f"--osc-ahead {ahead:g}: must be between 0 and 2000 ms")
    latency = float(getattr(args, "latency_offset", 0.0))
    if not -1000.0 <= latency <= 1000.0:  # nan and inf too
        raise LivedanceError(f"--latency-offset {latency:g}: must be between -1000 and "
                             "1000 ms")
    if ahead and not osc:
        raise LivedanceError("--osc-ahead needs --osc HOST:PORT")
    follow = bool(getattr(args, "link_follow", False))
    if follow and args.link:
        raise LivedanceError("--link and --link-follow: choose one (lead or follow the session)")
    resolume = [parse_host_port(v, "--resolume") for v in args.resolume]
    return {"osc": osc, "vmc": vmc, "resolume": resolume, "prefix": prefix,
            "ahead": ahead / 1000.0, "follow": follow, "latency": latency / 1000.0}


def make_sinks(args, skeleton, fps: float, source: str = "", motions=None,
               position: str = "song", read_ahead: float = 0.0) -> list:
    """The sinks the options ask for, every destination checked first (one-line errors,
    before anything is computed).

    Parameters
    ----------
    args : argparse.Namespace
        With the options of :func:`add_sink_arguments`.
    skeleton : Skeleton
    fps : float
        The output frame rate (the BVH take's).
    source : str
        What is danced (the event log's first line).
    motions : collection of str, optional
        The figures with capture-trained motion (the event log's ``source_capture``).
    position : {"song", "section"}
        What the MIDI song position counts from.
    read_ahead : float
        Seconds the analysis runs ahead of what is heard (``--link-follow``).
    """
    o = check_sink_options(args)
    sinks: list = [OscSink(h, p, o["prefix"], skeleton=skeleton, ahead=o["ahead"])
                   for h, p in o["osc"]]
    sinks += [VmcSink(h, p, skeleton=skeleton) for h, p in o["vmc"]]
    sinks += [ResolumeSink(h, p) for h, p in o["resolume"]]
    if args.events:
        sinks.append(EventLog(args.events, force=args.force, source=source, motions=motions))
    if args.bvh:
        sinks.append(BvhRecorder(args.bvh, skeleton, fps, force=args.force))
    if args.midi is not None:
        # mido/python-rtmidi: a MIDI back end is loaded only when a MIDI clock is asked for
        from livedance.sinks.midiclock import MidiClockSink

        sinks.append(MidiClockSink(args.midi, position=position))
    if args.link or o["follow"]:
        # the Link library starts network threads on import: only when Link is asked for
        from livedance.sinks.link import LinkFollow, LinkSink

        sinks.append(LinkFollow(read_ahead) if o["follow"] else LinkSink())
    if args.window:
        # pygame: heavy, and only needed for a window
        from livedance.sinks.window import WindowSink

        sinks.append(WindowSink(skeleton))
    return sinks


def check_motion_args(args, max_fps: float) -> None:
    """The span, frame rate and variation options of ``render``/``play``: one-line errors."""
    if args.start < 0 or (args.duration is not None and args.duration <= 0):
        raise LivedanceError("--start must be >= 0 and --duration > 0")
    if not 10 <= args.fps <= max_fps:
        raise LivedanceError(f"--fps must be between 10 and {max_fps:g}")
    if args.variation < 0:
        raise LivedanceError("--variation must be >= 0")


def add_dance_arguments(p) -> None:
    """The dance options shared by ``render``, ``play`` and ``live``: ``--model``, ``--style``,
    ``--scenario``, ``--seed``, ``--method``, ``--variation``."""
    p.add_argument("--model", help="model file (default: models/default.ldm)")
    p.add_argument("--style", help="force a style code (C, R, T) instead of classifying")
    p.add_argument("--scenario", choices=SCENARIOS, default="best", help="synthesis scenario")
    p.add_argument("--seed", type=int, default=0, help="random seed (figures and variation)")
    p.add_argument("--method", choices=["mlpg", "thesis"], default="mlpg",
                   help="motion generation: MLPG (default) or the thesis' sampler (§6.3.2)")
    p.add_argument("--variation", type=float, default=0.5,
                   help="random variation of the figures (0 = the mean performance; 0.5)")
