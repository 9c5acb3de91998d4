"""User-facing errors.

Anything the user can cause (a missing file, a corrupt model, a bad argument) raises
:class:`LivedanceError` with a one-line message naming the file and the problem.  The CLI prints
it as ``livedance: error: <message>`` and exits with code 2; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import errno
import os
import re
import signal
import stat
import warnings
from pathlib import Path

#: The signals that stop a command cleanly (Ctrl-C, ``kill``, a closed terminal): the CLI's
#: handler (:mod:`livedance.cli.signals`) and the worker pool, which holds them while it forks
#: (:func:`livedance.pool.held_signals`), read this one tuple.
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                     if hasattr(signal, n))


class LivedanceError(Exception):
    """An error caused by the user's input, reported in one line without a traceback."""

    exit_code = 2


class LivedanceWarning(UserWarning):
    """Something the user should know, printed by the CLI as one ``livedance: warning:`` line
    (a cut file decoded as far as it goes, a damaged cache entry recomputed, a sink whose sends
    fail, a stale temporary file)."""


def display_path(path: str | os.PathLike) -> str:
    """``path`` as printed in a one-line message: as is, or quoted with its control characters
    escaped (``'a\\nb.wav'``) when it holds any (a newline in a file name must not break the
    line)."""
    s = os.fspath(path)
    if isinstance(s, bytes):
        s = os.fsdecode(s)
    return s if s.isprintable() else repr(s)


def one_line(text: str) -> str:
    """``text`` with every non-printable character (newline, tab, escape…) escaped, so that a
    message stays on one line whatever file names it quotes."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


_KINDS = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _not_regular(mode: int) -> str | None:
    for test, what in _KINDS:
        if test(mode):
            return what
    return None


def check_readable_file(path: str | os.PathLike) -> Path:
    """Return ``path`` as a :class:`Path` if it is a readable, non-empty regular file.

    Raises :class:`LivedanceError` otherwise (missing, a directory, unreadable, empty).
    """
    p = Path(path)
    q = display_path(p)
    if not p.exists():
        raise LivedanceError(f"{q}: no such file")
    if p.is_dir():
        raise LivedanceError(f"{q}: is a directory, expected a file")
    mode = p.stat().st_mode
    what = _not_regular(mode)
    if what:
        raise LivedanceError(f"{q}: is {what}, not a regular file (livedance reads files "
                             "it can seek in)")
    if not os.access(p, os.R_OK):
        raise LivedanceError(f"{q}: permission denied")
    if p.stat().st_size == 0:
        raise LivedanceError(f"{q}: file is empty")
    return p


def check_readable_dir(path: str | os.PathLike) -> Path:
    """Return ``path`` as a :class:`Path` if it is a readable, listable directory."""
    p = Path(path)
    q = display_path(p)
    if not p.exists():
        raise LivedanceError(f"{q}: no such directory")
    if not p.is_dir():
        raise LivedanceError(f"{q}: not a directory")
    if not os.access(p, os.R_OK | os.X_OK):
        raise LivedanceError(f"{q}: permission denied (cannot read directory)")
    try:
        next(iter(p.iterdir()), None)
    except OSError as exc:
        raise LivedanceError(f"{q}: cannot read directory ({exc.strerror or exc})") from exc
    return p


def check_output_path(path: str | os.PathLike, force: bool = False) -> Path:
    """Return ``path`` as a :class:`Path` that may be written.

    Refuses to overwrite an existing file unless ``force``; refuses directories and special
    files (a FIFO, a device); creates no parent directories silently (a missing parent is an
    error naming it).  A partial output that a killed run left next to it (``.NAME.rec-PID``,
    ``.NAME.tmp-PID``) is named in a :class:`LivedanceWarning` (:func:`stale_partials`).
    """
    p = Path(path)
    q = display_path(p)
    if p.is_dir():
        raise LivedanceError(f"{q}: is a directory, expected an output file name")
    if p.exists() and _not_regular(p.stat().st_mode):
        raise LivedanceError(f"{q}: is {_not_regular(p.stat().st_mode)}, not a file livedance "
                             "can write atomically")
    if p.exists() and not force:
        raise LivedanceError(f"{q}: already exists (use --force to overwrite)")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise LivedanceError(f"{q}: directory {display_path(parent)} does not exist")
    if not os.access(parent, os.W_OK):
        raise LivedanceError(f"{q}: directory {display_path(parent)} is not writable")
    for stale, pid in stale_partials(p):
        warnings.warn(f"{display_path(stale)}: a partial output of {p.name} left by a run that "
                      f"was killed (process {pid} is gone); delete it when you no longer need "
                      "it", LivedanceWarning, stacklevel=2)
    return p


_PARTIAL = re.compile(r"^\.(?P<base>.+)\.(?:tmp|rec)-(?P<pid>\d+)(?P<suffix>\.[^.]*)?$")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # someone else's process
    return True


def stale_partials(path: str | os.PathLike) -> list[tuple[Path, int]]:
    """Temporary files of ``path`` (``.NAME.tmp-PID``, ``.NAME.rec-PID``, ``.STEM.tmp-PID.EXT``:
    what :func:`atomic_write_bytes`, :class:`atomic_output` and the BVH recorder write before
    the rename) whose process no longer runs: left behind by a ``kill -9`` or a power cut.
    Returns ``[(partial, pid)]``."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    out = []
    try:
        names = [e.name for e in os.scandir(parent) if e.name.startswith(".")]
    except OSError:
        return []
    for name in names:
        m = _PARTIAL.match(name)
        if m is None:
            continue
        base, suffix, pid = m["base"], m["suffix"] or "", int(m["pid"])
        if (base + suffix == p.name or (base == p.stem and suffix == p.suffix)) \
                and pid != os.getpid() and not _alive(pid):
            out.append((parent / name, pid))
    return sorted(out)


#: errno values that mean "the disk, not the input": a write error names the output file.
_WRITE_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EIO}


def write_error(path: str | os.PathLike, exc: OSError) -> LivedanceError:
    """A one-line error naming ``path`` for a failed write (``[Errno 28] No space left on
    device`` names no file by itself)."""
    return LivedanceError(f"{display_path(path)}: cannot write it ({exc.strerror or exc})")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename.

    A crash or error mid-way never leaves a half-written file in place of the user's.
    """
    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except OSError as exc:
        raise write_error(p, exc) from exc
    finally:
        if tmp.exists():
            tmp.unlink()


class atomic_output:  # noqa: N801 - used as a context manager like open()
    """Context manager giving a temporary path next to ``path``; renamed onto it on success.

    >>> with atomic_output("out.png") as tmp:   # doctest: +SKIP
    ...     fig.savefig(tmp)

    On an exception (Ctrl-C and SIGTERM included) the temporary file is removed and ``path``
    is left untouched; a failed write (a full disk) becomes a :class:`LivedanceError` naming
    ``path``.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        suffix = "".join(self.path.suffixes[-1:])
        self.tmp = self.path.with_name(f".{self.path.stem}.tmp-{os.getpid()}{suffix}")

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None and self.tmp.exists():
            try:
                os.replace(self.tmp, self.path)
            except OSError as err:
                self.tmp.unlink(missing_ok=True)
                raise write_error(self.path, err) from err
            return
        if self.tmp.exists():
            self.tmp.unlink()
        if isinstance(exc, OSError) and not isinstance(exc, LivedanceError) and (
                exc.errno in _WRITE_ERRORS or exc.filename == str(self.tmp)):
            raise write_error(self.path, exc) from exc
