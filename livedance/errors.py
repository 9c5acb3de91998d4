"""User-facing errors.

Anything the user can cause (a missing file, a corrupt model, a bad argument) raises
:class:`LivedanceError` with a one-line message naming the file and the problem.  The CLI prints
it as ``livedance: error: <message>`` and exits with code 2; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import os
from pathlib import Path


class LivedanceError(Exception):
    """An error caused by the user's input, reported in one line without a traceback."""

    exit_code = 2


def check_readable_file(path: str | os.PathLike) -> Path:
    """Return ``path`` as a :class:`Path` if it is a readable, non-empty regular file.

    Raises :class:`LivedanceError` otherwise (missing, a directory, unreadable, empty).
    """
    p = Path(path)
    if not p.exists():
        raise LivedanceError(f"{p}: no such file")
    if p.is_dir():
        raise LivedanceError(f"{p}: is a directory, expected a file")
    if not os.access(p, os.R_OK):
        raise LivedanceError(f"{p}: permission denied")
    if p.stat().st_size == 0:
        raise LivedanceError(f"{p}: file is empty")
    return p


def check_readable_dir(path: str | os.PathLike) -> Path:
    """Return ``path`` as a :class:`Path` if it is a readable, listable directory."""
    p = Path(path)
    if not p.exists():
        raise LivedanceError(f"{p}: no such directory")
    if not p.is_dir():
        raise LivedanceError(f"{p}: not a directory")
    if not os.access(p, os.R_OK | os.X_OK):
        raise LivedanceError(f"{p}: permission denied (cannot read directory)")
    try:
        next(iter(p.iterdir()), None)
    except OSError as exc:
        raise LivedanceError(f"{p}: cannot read directory ({exc.strerror or exc})") from exc
    return p


def check_output_path(path: str | os.PathLike, force: bool = False) -> Path:
    """Return ``path`` as a :class:`Path` that may be written.

    Refuses to overwrite an existing file unless ``force``; refuses directories; creates no
    parent directories silently (a missing parent is an error naming it).
    """
    p = Path(path)
    if p.is_dir():
        raise LivedanceError(f"{p}: is a directory, expected an output file name")
    if p.exists() and not force:
        raise LivedanceError(f"{p}: already exists (use --force to overwrite)")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise LivedanceError(f"{p}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise LivedanceError(f"{p}: directory {parent} is not writable")
    return p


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
    finally:
        if tmp.exists():
            tmp.unlink()


class atomic_output:  # noqa: N801 - used as a context manager like open()
    """Context manager giving a temporary path next to ``path``; renamed onto it on success.

    >>> with atomic_output("out.png") as tmp:   # doctest: +SKIP
    ...     fig.savefig(tmp)

    On an exception the temporary file is removed and ``path`` is left untouched.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        suffix = "".join(self.path.suffixes[-1:])
        self.tmp = self.path.with_name(f".{self.path.stem}.tmp-{os.getpid()}{suffix}")

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None and self.tmp.exists():
            os.replace(self.tmp, self.path)
        elif self.tmp.exists():
            self.tmp.unlink()
