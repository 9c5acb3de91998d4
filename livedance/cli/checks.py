"""Checks every command makes before any work: outputs that clash, option ranges.

Two outputs given the same path would overwrite each other (``features S -o x --plot x`` left
only the PNG), and an output that is an input replaces it (``beats IN -o IN --force``).
:func:`check_distinct` refuses both in one line naming the two, before anything is decoded.
"""

from __future__ import annotations

import os
from pathlib import Path

from livedance.errors import LivedanceError, display_path


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether two paths name the same file (through links, ``..`` and hard links)."""
    pa, pb = Path(a), Path(b)
    try:
        if pa.exists() and pb.exists():
            return os.path.samefile(pa, pb)
    except OSError:
        pass
    return os.path.realpath(pa) == os.path.realpath(pb)


def check_distinct(outputs: list[tuple[str, str | os.PathLike | None]],
                   inputs: list[tuple[str, str | os.PathLike | None]] = ()) -> None:
    """Refuse outputs that are the same file as each other or as an input file.

    ``outputs`` / ``inputs``: ``(option, path)`` pairs (``path`` ``None`` when not given;
    directories among the inputs are skipped).  Raises a one-line
    :class:`~livedance.errors.LivedanceError` naming both options and paths."""
    outs = [(o, p) for o, p in outputs if p]
    ins = [(o, p) for o, p in inputs if p and not Path(p).is_dir()]
    for i, (oa, pa) in enumerate(outs):
        for ob, pb in outs[i + 1:]:
            if same_file(pa, pb):
                raise LivedanceError(f"{oa} {display_path(pa)} and {ob} {display_path(pb)} are "
                                     "the same file: give each output its own name")
        for ib, pb in ins:
            if same_file(pa, pb):
                raise LivedanceError(f"{oa} {display_path(pa)} is the input {ib} "
                                     f"{display_path(pb)}: livedance never writes over its "
                                     "input; choose another output name")


def check_range(option: str, value, lo=None, hi=None, unit: str = "") -> None:
    """``value`` of ``option`` within ``[lo, hi]`` (``None``: unbounded), else one line."""
    if value is None:
        return
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        if lo is not None and hi is not None:
            want = f"between {lo:g} and {hi:g}"
        elif lo is not None:
            want = f">= {lo:g}"
        else:
            want = f"<= {hi:g}"
        raise LivedanceError(f"{option} {value:g}: must be {want}{' ' + unit if unit else ''}")


class removed_if_unused:  # noqa: N801 - a context manager, used like open()
    """``with removed_if_unused(path):`` — a directory the command creates (``--plots DIR``)
    is removed again when the command fails before writing into it, so a refused or
    interrupted run leaves nothing behind."""

    def __init__(self, path: str | os.PathLike | None):
        self.path = Path(path) if path else None
        self.existed = self.path is None or self.path.exists()

    def __enter__(self) -> removed_if_unused:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None or self.existed or not self.path.is_dir():
            return
        try:
            self.path.rmdir()  # only if still empty
        except OSError:
            pass
