"""A growing record of a stream's rows, read by absolute index, with a bounded window.

A live stage keeps some of what it has seen: beat times, feature frames, per-beat fits.  It
appends rows as they come and reads them by their absolute index in the stream (beat 1234 is
beat 1234 however many came before it).  :class:`History` is that record: rows are appended
in amortised O(1) (a buffer grown by doubling), read as one contiguous view, and everything
before an index may be dropped, so that a stream of any length keeps bounded memory while
indices stay absolute.  With ``keep`` set it drops by itself, keeping at least the last
``keep`` rows.
"""

from __future__ import annotations

import numpy as np

__all__ = ["History"]


class History:
    """Rows of one shape and dtype, appended at the end, indexed from the stream's start.

    Parameters
    ----------
    row_shape : tuple of int
        Shape of one row (``()`` for scalars, ``(36,)`` for feature frames).
    dtype : numpy dtype
        Element type.
    capacity : int
        Initial buffer rows (grown by doubling).
    keep : int or None
        Rows kept at least; older ones are dropped as new ones come (``None``: all kept).

    Attributes
    ----------
    start : int
        Absolute index of the oldest row kept.
    end : int
        Absolute index one past the newest row (= rows appended since :meth:`clear`).
    """

    def __init__(self, row_shape: tuple[int, ...] = (), dtype=np.float64, capacity: int = 256,
                 keep: int | None = None):
        if keep is not None and keep < 1:
            raise ValueError("keep must be >= 1 row (or None)")
        self.row_shape, self.dtype = tuple(row_shape), np.dtype(dtype)
        self.capacity, self.keep = max(1, int(capacity)), keep
        self.clear()

    def clear(self) -> None:
        """Forget every row; indices start again at 0."""
        self._buf = np.zeros((self.capacity,) + self.row_shape, dtype=self.dtype)
        self._off = 0  # buffer row of the oldest kept row
        self._n = 0  # rows kept
        self.start = 0

    @property
    def end(self) -> int:
        return self.start + self._n

    def __len__(self) -> int:
        """Rows kept (``end - start``)."""
        return self._n

    def view(self) -> np.ndarray:
        """The rows kept, oldest first, as a view ``(end - start, *row_shape)``: valid until
        the next append or drop."""
        return self._buf[self._off: self._off + self._n]

    def since(self, index: int) -> np.ndarray:
        """The rows from absolute ``index`` (clipped to :attr:`start`) to the end, a view."""
        return self.view()[max(0, int(index) - self.start):]

    def __getitem__(self, index: int):
        """The row at absolute ``index`` (``start <= index < end``)."""
        i = int(index) - self.start
        if not 0 <= i < self._n:
            raise IndexError(f"row {index} is not kept (rows {self.start}..{self.end - 1})")
        return self._buf[self._off + i]

    def append(self, row) -> None:
        """Append one row."""
        self._room(1)
        self._buf[self._off + self._n] = row
        self._n += 1
        self._bound()

    def extend(self, rows) -> None:
        """Append rows ``(k, *row_shape)``."""
        rows = np.asarray(rows, dtype=self.dtype)
        k = len(rows)
        if k == 0:
            return
        self._room(k)
        self._buf[self._off + self._n: self._off + self._n + k] = rows
        self._n += k
        self._bound()

    def drop_before(self, index: int) -> None:
        """Forget the rows before absolute ``index`` (no-op for rows already gone)."""
        k = min(max(0, int(index) - self.start), self._n)
        self._off += k
        self._n -= k
        self.start += k

    def _bound(self) -> None:
        if self.keep is not None and self._n > 2 * self.keep:
            self.drop_before(self.end - self.keep)

    def _room(self, k: int) -> None:
        """Make room for ``k`` more rows: move the kept rows to the buffer's front when
        dropped rows fill half of it, else grow it by doubling."""
        if self._off + self._n + k <= len(self._buf):
            return
        need = self._n + k
        if need <= len(self._buf) // 2 + 1 and self._off:
            self._buf[: self._n] = self._buf[self._off: self._off + self._n]
        else:
            grown = np.zeros((max(2 * len(self._buf), need),) + self.row_shape,
                             dtype=self.dtype)
            grown[: self._n] = self._buf[self._off: self._off + self._n]
            self._buf = grown
        self._off = 0
