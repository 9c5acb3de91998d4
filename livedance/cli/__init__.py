"""The ``livedance`` command line.

Each sub-command lives in its own module in this package and exposes
``register(subparsers) -> argparse.ArgumentParser`` which sets ``func(args) -> int`` as the
parser default.  :func:`main` catches :class:`~livedance.errors.LivedanceError` (and the usual
I/O errors) and prints one line on stderr with exit code 2; ``--debug`` re-raises.

Faults are handled here once for every command (docs/faults.md):

* Ctrl-C, SIGTERM and SIGHUP stop the command cleanly (:mod:`livedance.cli.signals`); the exit
  code is ``128 + signal``;
* warnings are printed as one ``livedance: warning:`` line each;
* ``--strict`` refuses damaged input (a cut audio file) instead of using what decodes;
* a reader that closes the pipe (``livedance beats x.mp3 | head -1``) ends the command quietly
  (exit 141, as a Unix tool killed by SIGPIPE);
* a message stays on one line whatever file names it quotes.

Only the module of the command that runs is imported (``livedance --help`` lists every command
from :data:`COMMANDS` without importing any of them), so ``--help`` stays fast while each
command module imports what it needs at its top.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal as _signal
import sys
import warnings

from livedance import __version__
from livedance.cli import signals
from livedance.errors import LivedanceError, one_line

#: Sub-commands and their help lines, in the order ``--help`` lists them.  Each command's module
#: ``livedance.cli.<name>`` registers it with this help line (tests/test_faults.py checks).
COMMANDS = {
    "demo": "make a tune and render the avatar dancing to it (no downloads needed)",
    "features": "extract MFCC (39/frame) or CSCC (36/frame) features of an audio file",
    "beats": "find beats, tempo and bar lines (downbeats, meter 3 or 4) of an audio file",
    "devices": "list audio input devices (PortAudio)",
    "corpus": "inspect a dance corpus (ChoreoNet or manifest) and export figure takes as BVH",
    "classify": "tell the dance style of a song (cha-cha, rumba, tango, waltz)",
    "choreograph": "choose dance figures for a song, on its beats and bars",
    "render": "render the avatar dancing to a song as an H.264 MP4 with the song's audio",
    "play": "dance a song in real time: stream the pose over OSC/VMC, record BVH, show it",
    "live": "dance live to a sound card input (or a file played as live), streaming the pose",
    "events": "read an event log written with --events (livedance play / live)",
    "train": "train the style classifier, figure, choreography and exchangeable-figure models",
    "evaluate": "cross-validate choreography synthesis and style classification by piece",
    "discover": "find recurrent music and dance patterns without labels and how they co-occur",
    "abtest": "subjective A/B test of choreographies in a browser (thesis §6.4.2, Table 6.4)",
    "capture": "multicamera colour-marker motion capture: calibrate, track to C3D, review",
}

#: Sub-command modules, in the order ``--help`` lists them.
COMMAND_MODULES = list(COMMANDS)

#: Options of ``livedance`` itself (before the command).
_TOP_FLAGS = {"--debug", "--strict", "--version", "-h", "--help"}


class _Formatter(argparse.RawDescriptionHelpFormatter):
    pass


class _Parser(argparse.ArgumentParser):
    """An argument error in one line, like every other error (no usage block)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see '{self.prog} --help')\n")


def build_parser(only: str | None | bool = None) -> argparse.ArgumentParser:
    """The argument parser.  ``only=None`` registers every command fully (imports every
    command module); ``only="beats"`` registers that one and lists the others by name and help
    line; ``only=False`` lists them all without importing any."""
    parser = _Parser(
        prog="livedance",
        description="Listen to music and make a 3D avatar dance to it, on the beat.",
        epilog="Run 'livedance COMMAND --help' for a command's options and an example.",
        formatter_class=_Formatter,
    )
    parser.add_argument("--version", action="version", version=f"livedance {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show full tracebacks on errors (for bug reports)"
    )
    parser.add_argument("--strict", action="store_true", help=STRICT_HELP)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        if only is None or only == name:
            mod = importlib.import_module(f"livedance.cli.{name}")
            mod.register(sub)
        else:
            sub.add_parser(name, help=COMMANDS[name], add_help=False)
    return parser


STRICT_HELP = ("refuse damaged input (an audio file cut short) instead of using what decodes "
               "with a warning")


def add_command(
    sub: argparse._SubParsersAction, name: str, help: str | None = None, example: str = "",
    description: str = ""
) -> argparse.ArgumentParser:
    """Create a sub-command parser whose ``--help`` ends with an example (``help`` defaults to
    the command's line in :data:`COMMANDS`)."""
    help = help if help is not None else COMMANDS[name]
    p = sub.add_parser(
        name,
        help=help,
        description=(description or help),
        epilog=f"example:\n  {example}",
        formatter_class=_Formatter,
    )
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--strict", action="store_true", default=argparse.SUPPRESS, help=STRICT_HELP)
    return p


def _command_of(argv: list[str]) -> str | None:
    """The sub-command named in ``argv`` (the first word that is not a top-level option)."""
    for a in argv:
        if a in _TOP_FLAGS:
            continue
        return a if a in COMMANDS else None
    return None


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line each: ``livedance: warning: <message>``."""
    text = one_line(str(message).splitlines()[0] if str(message) else category.__name__)
    try:
        (file or sys.stderr).write(f"livedance: warning: {text}\n")
    except (OSError, ValueError):
        pass


def _quiet_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so the interpreter's final flush does
    not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv or os.environ.get("LIVEDANCE_DEBUG") == "1"
    old_handlers = signals.install()
    old_show = warnings.showwarning
    warnings.showwarning = _show_warning
    strict_env = os.environ.get("LIVEDANCE_STRICT")
    try:
        return _run(argv, debug)
    finally:
        warnings.showwarning = old_show
        signals.restore(old_handlers)
        if strict_env is None:
            os.environ.pop("LIVEDANCE_STRICT", None)
        else:
            os.environ["LIVEDANCE_STRICT"] = strict_env


def _run(argv: list[str], debug: bool) -> int:
    try:
        name = _command_of(argv)
        parser = build_parser(name if name else False)
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help, --version, an argument error (already printed)
            return exc.code if isinstance(exc.code, int) else 2
        if args.command is None:
            parser.print_help()
            return 0
        if getattr(args, "strict", False):
            os.environ["LIVEDANCE_STRICT"] = "1"  # worker processes see it too
        rc = int(args.func(args) or 0)
        sys.stdout.flush()
        if signals.received():  # a command that stops cleanly on a signal (play, live)
            print(f"livedance: interrupted ({signals.name()})", file=sys.stderr)
            return signals.exit_code()
        return rc
    except LivedanceError as exc:
        if debug:
            raise
        print(f"livedance: error: {one_line(str(exc))}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:
        if debug and not isinstance(exc, signals.Stopped):
            raise
        sig = exc.signum if isinstance(exc, signals.Stopped) else _signal.SIGINT
        print(f"livedance: interrupted ({signals.name(sig)})", file=sys.stderr)
        return signals.exit_code(sig)
    except BrokenPipeError:
        _quiet_stdout()  # the reader has gone: stop quietly, as Unix tools do
        return 128 + _signal.SIGPIPE
    except (OSError, ValueError, MemoryError) as exc:
        if signals.received() and not debug:  # the stop, turned into this error (see below)
            return _interrupted()
        if debug:
            raise
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"livedance: error: {one_line(msg)} (run with --debug for details)",
              file=sys.stderr)
        return 2
    except Exception:
        # a stop signal that lands inside a C extension (numpy importing, a decoder) can come
        # out as another error carrying the Stopped as its context: still the clean stop
        if signals.received() and not debug:
            return _interrupted()
        raise


def _interrupted() -> int:
    """The one line and the exit code of a command a stop signal ended."""
    print(f"livedance: interrupted ({signals.name()})", file=sys.stderr)
    return signals.exit_code()
