"""A streaming BVH recorder: the header first, frames appended as they come, finished on close.

The take is written to a hidden file next to the target (``.<name>.rec-<pid>``): the BVH header
of :func:`livedance.motion.bvh.bvh_text` with a fixed-width frame count, then one text row per
frame as it arrives (constant memory, a take of any length).  :meth:`BvhRecorder.close` fixes
the count and moves the take onto the target through a second temporary file and an atomic
rename, so the result is byte for byte what :func:`~livedance.motion.bvh.write_bvh` writes for
the same frames, and the user's file is never half-written: an error (or :meth:`abort`)
removes the temporary files and leaves any existing file untouched.

The count written is that of the complete rows in the file, so a take stopped anywhere — Ctrl-C,
SIGTERM between a row and its count — says exactly how many frames it holds.  When a write
fails (a full disk), recording stops with one :class:`~livedance.errors.LivedanceWarning` naming
the file and :attr:`BvhRecorder.failed` set; :meth:`close` then keeps the rows recorded before
the failure if they can still be written, else raises one line naming the file.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from livedance.errors import LivedanceError, LivedanceWarning, check_output_path, display_path
from livedance.frames import Frame
from livedance.motion.bvh import UNITS, bvh_text
from livedance.sinks.base import Sink

_COUNT_WIDTH = 12


class BvhRecorder(Sink):
    """Record pose frames of ``skeleton`` at ``fps`` into the BVH file ``path``.

    ``units`` as :func:`~livedance.motion.bvh.write_bvh`; ``force`` allows replacing an existing
    file (otherwise a one-line :class:`LivedanceError` at construction).  :meth:`send` takes a
    :class:`Frame`, :meth:`add` a raw pose ``(n_dof,)``; ``frames`` counts them.
    """

    every_frame = True
    name = "bvh"

    def __init__(self, path: str | os.PathLike, skeleton, fps: float, units: str = "m",
                 force: bool = False):
        self.path = check_output_path(path, force=force)
        if units not in UNITS:
            raise ValueError(f"units must be one of {', '.join(UNITS)}")
        if fps <= 0:
            raise ValueError("fps must be positive")
        self.skeleton, self.fps, self.units = skeleton, float(fps), units
        self.scale = UNITS[units]
        text = bvh_text(skeleton, np.zeros((0, skeleton.n_dof)), fps, units)
        head, sep, tail = text.partition("Frames: 0\n")
        if not sep:
            raise RuntimeError("unexpected BVH header layout")
        self._head, self._time_line = head, tail  # tail = "Frame Time: ...\n"
        self._fmt = " ".join(["%.6f"] * skeleton.n_dof) + "\n"
        self._rec = self.path.with_name(f".{self.path.name}.rec-{os.getpid()}")
        self._fh = None
        self._rows_at = 0
        self.frames = 0
        self.done = False
        self.failed: OSError | None = None

    def describe(self) -> str:
        return f"BVH {self.path}"

    def open(self) -> BvhRecorder:
        if self._fh is not None:
            return self
        try:
            self._fh = open(self._rec, "w", encoding="ascii", newline="\n")
            self._fh.write(self._head)
            self._fh.write(f"Frames: {0:>{_COUNT_WIDTH}}\n{self._time_line}")
            self._fh.flush()
            self._rows_at = self._fh.tell()
        except OSError as exc:
            if self._fh is not None:
                self._fh.close()
                self._fh = None
            self._rec.unlink(missing_ok=True)
            raise LivedanceError(f"{display_path(self.path)}: cannot record the BVH take "
                                 f"({exc.strerror or exc})") from exc
        self.frames = 0
        return self

    def add(self, angles: np.ndarray) -> None:
        """Append one pose ``(n_dof,)`` (m, rad); nothing once recording has failed."""
        if self.failed is not None:
            return
        if self._fh is None:
            self.open()
        a = np.asarray(angles, dtype=float)
        if a.shape != (self.skeleton.n_dof,):
            raise ValueError(f"expected {self.skeleton.n_dof} values per frame, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("pose frame contains NaN or inf")
        v = np.empty_like(a)
        v[:3] = a[:3] * self.scale
        v[3:] = np.degrees(a[3:])
        try:
            self._fh.write(self._fmt % tuple(v))
        except OSError as exc:
            self._fail(exc)
            return
        self.frames += 1

    def _fail(self, exc: OSError) -> None:
        self.failed = exc
        warnings.warn(f"{display_path(self.path)}: recording stopped after {self.frames} "
                      f"frames ({exc.strerror or exc}); the show goes on", LivedanceWarning,
                      stacklevel=3)

    def send(self, frame: Frame) -> None:
        self.add(frame.angles)

    def close(self) -> None:
        """Fix the frame count and move the take onto :attr:`path` (atomically)."""
        if self._fh is None:
            if not self.done:
                self.open()  # nothing was recorded: still write a valid, empty take
            else:
                return
        fh, self._fh = self._fh, None
        final = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        try:
            try:
                fh.close()
            except OSError as exc:  # the last rows did not reach the disk
                self.failed = self.failed or exc
            n, end = _complete_rows(self._rec, self._rows_at)
            with open(self._rec, "rb") as src, open(final, "wb") as dst:
                dst.write(f"{self._head}Frames: {n}\n{self._time_line}".encode("ascii"))
                src.seek(self._rows_at)
                left = end - self._rows_at
                while left > 0:
                    chunk = src.read(min(left, 1 << 20))
                    if not chunk:
                        break
                    dst.write(chunk)
                    left -= len(chunk)
                dst.flush()
                os.fsync(dst.fileno())
            os.replace(final, self.path)
            self.frames = n
        except OSError as exc:
            raise LivedanceError(f"{display_path(self.path)}: cannot write the BVH take "
                                 f"({exc.strerror or exc}); nothing was saved") from exc
        finally:
            if not fh.closed:
                try:
                    fh.close()
                except OSError:
                    pass
            for p in (final, self._rec):
                Path(p).unlink(missing_ok=True)
            self.done = True

    def abort(self) -> None:
        """Discard the take: remove the temporary file, leave :attr:`path` untouched."""
        if self._fh is not None:
            try:
                self._fh.close()
            except OSError:
                pass
            self._fh = None
        self._rec.unlink(missing_ok=True)
        self.done = True


def _complete_rows(path: Path, rows_at: int) -> tuple[int, int]:
    """``(complete rows, offset just past the last one)`` of the frame rows from ``rows_at``:
    a row cut short by a stop or a full disk is not counted."""
    n, end, pos = 0, rows_at, rows_at
    with open(path, "rb") as fh:
        fh.seek(rows_at)
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            k = chunk.count(b"\n")
            if k:
                n += k
                end = pos + chunk.rfind(b"\n") + 1
            pos += len(chunk)
    return n, end
