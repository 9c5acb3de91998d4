"""Stopping a command: Ctrl-C, SIGTERM and SIGHUP all stop it the same clean way.

``kill``, systemd, ``docker stop`` and a closed terminal send SIGTERM or SIGHUP, whose default
action kills Python on the spot: no ``finally``, no context manager, so a BVH take keeps its
``Frames: 0`` header in a hidden ``.rec`` file and a video's temporary file stays behind.
:func:`install` gives the three signals one handler that raises :class:`Stopped`, a
:class:`KeyboardInterrupt`, in the main thread: everything that cleans up after Ctrl-C (the
player closing its sinks, :class:`~livedance.errors.atomic_output` removing its temporary
file, a pool terminating its workers) cleans up after the others too.  The command's exit code
is then ``128 + signal`` (130 for Ctrl-C, 143 for SIGTERM, 129 for SIGHUP), as a shell reports a
process killed by it.

While a command cleans up, a repeated signal is ignored (a second Ctrl-C would otherwise break
the cleanup it waits for); a third one ends the process at once.
"""

from __future__ import annotations

import os
import signal
import threading

from livedance.errors import STOP_SIGNALS


class Stopped(KeyboardInterrupt):
    """Raised in the main thread by a stop signal; ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


_received: list[int] = []


def _handler(signum, frame) -> None:
    _received.append(int(signum))
    if len(_received) == 1:
        raise Stopped(signum)
    if len(_received) >= 3:  # the user insists: stop now
        os._exit(128 + _received[0])


def install() -> dict:
    """Route :data:`STOP_SIGNALS` to the clean stop; returns the previous handlers (for
    :func:`restore`).  Does nothing outside the main thread (where Python cannot set them)."""
    _received.clear()
    if threading.current_thread() is not threading.main_thread():
        return {}
    old = {}
    for s in STOP_SIGNALS:
        old[s] = signal.signal(s, _handler)
    return old


def restore(old: dict) -> None:
    """Put back the handlers :func:`install` replaced."""
    for s, h in old.items():
        signal.signal(s, h if h is not None else signal.SIG_DFL)


def received() -> int | None:
    """The first stop signal received since :func:`install`, or ``None``."""
    return _received[0] if _received else None


def exit_code(signum: int | None = None) -> int:
    """``128 + signal`` of ``signum`` (default: the signal received, else SIGINT)."""
    s = signum if signum is not None else (received() or signal.SIGINT)
    return 128 + int(s)


def name(signum: int | None = None) -> str:
    s = signum if signum is not None else (received() or signal.SIGINT)
    return signal.Signals(s).name
