"""The ``livedance`` command line.

Each sub-command lives in its own module in this package and exposes
``register(subparsers) -> argparse.ArgumentParser`` which sets ``func(args) -> int`` as the
parser default.  :func:`main` catches :class:`~livedance.errors.LivedanceError` (and the usual
I/O errors) and prints one line on stderr with exit code 2; ``--debug`` re-raises.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from livedance import __version__
from livedance.errors import LivedanceError

#: Sub-command modules, in the order ``--help`` lists them.
COMMAND_MODULES = [
    "demo",
    "features",
    "beats",
    "devices",
    "corpus",
    "classify",
    "choreograph",
    "render",
    "play",
    "live",
    "train",
    "evaluate",
    "discover",
    "capture",
]


class _Formatter(argparse.RawDescriptionHelpFormatter):
    pass


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="livedance",
        description="Listen to music and make a 3D avatar dance to it, on the beat.",
        epilog="Run 'livedance COMMAND --help' for a command's options and an example.",
        formatter_class=_Formatter,
    )
    parser.add_argument("--version", action="version", version=f"livedance {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show full tracebacks on errors (for bug reports)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        mod = importlib.import_module(f"livedance.cli.{name}")
        mod.register(sub)
    return parser


def add_command(
    sub: argparse._SubParsersAction, name: str, help: str, example: str, description: str = ""
) -> argparse.ArgumentParser:
    """Create a sub-command parser whose ``--help`` ends with an example."""
    p = sub.add_parser(
        name,
        help=help,
        description=(description or help),
        epilog=f"example:\n  {example}",
        formatter_class=_Formatter,
    )
    p.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv or os.environ.get("LIVEDANCE_DEBUG") == "1"
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 0
        return int(args.func(args) or 0)
    except LivedanceError as exc:
        if debug:
            raise
        print(f"livedance: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("livedance: interrupted", file=sys.stderr)
        return 130
    except (OSError, ValueError, MemoryError) as exc:
        if debug:
            raise
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"livedance: error: {msg} (run with --debug for details)", file=sys.stderr)
        return 2
