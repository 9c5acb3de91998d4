"""Shared by the dance-clock benchmarks (accents, live_tempo): the clock's loop as an option."""

from __future__ import annotations

import argparse
import inspect
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from livedance.live.engine import LiveEngine  # noqa: E402

#: the engine's own loop (``LiveEngine``'s ``lock`` default)
DEFAULT_LOCK = inspect.signature(LiveEngine).parameters["lock"].default


def add_lock_options(ap: argparse.ArgumentParser) -> None:
    """``--no-lock`` (the line through the last beats) and ``--lock A,B,TOL,HOLD``."""
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--no-lock", action="store_true",
                   help="the dance clock on the line through the last beats, not its loop")
    g.add_argument("--lock", help="the clock's loop: phase gain,tempo gain,tolerance,hold "
                                  f"(default {','.join(map(str, DEFAULT_LOCK))})")


def lock_of(args: argparse.Namespace) -> tuple[float, float, float, int] | None:
    """The ``lock`` the options ask for: ``None`` with ``--no-lock``, else ``--lock``'s or the
    engine's default."""
    if args.no_lock:
        return None
    if not args.lock:
        return DEFAULT_LOCK
    a, b, tol, hold = args.lock.split(",")
    return float(a), float(b), float(tol), int(hold)


def describe(lock: tuple | None) -> str:
    """How the clock follows the beats, for a bench's header."""
    return f"phase-locked loop {lock}" if lock else "line through the last beats"
