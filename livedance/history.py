"""A growing record of a stream's rows, read by absolute index, with a bounded window.

A live stage keeps some of what it has seen: beat times, feature frames, per-beat fits.  It
appends rows as they come and reads them by their absolute index in the stream (beat 1234 is
beat 1234 however many came before it).  :class:`History` is that record: rows are appended
in amortised O(1) (a buffer grown by doubling), read as one contiguous view, and everything
before an index may be dropped, so that a stream of any length keeps bounded memory while
indices stay absolute.  With ``keep`` set it drops by itself, keeping at least the last
``keep`` rows.  Rows once written are never moved in place: one writer may append while
readers in other threads read views taken before.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["History", "Record"]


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

    def clear(self, start: int = 0) -> None:
        """Forget every row; the next row appended has absolute index ``start``."""
        self._buf = np.zeros((self.capacity,) + self.row_shape, dtype=self.dtype)
        self._off = 0  # buffer row of the oldest kept row
        self._n = 0  # rows kept
        self.start = int(start)
        self._publish()

    def _publish(self) -> None:
        # one attribute store: a reader in another thread sees the old or the new state whole
        self._pub = (self._buf[self._off: self._off + self._n], self.start)

    @property
    def end(self) -> int:
        return self.start + self._n

    def __len__(self) -> int:
        """Rows kept (``end - start``)."""
        return self._n

    def view(self) -> np.ndarray:
        """The rows kept, oldest first, as a view ``(end - start, *row_shape)`` (rows appended
        later are not in it; it stays valid while the writer appends)."""
        return self._pub[0]

    def snapshot(self) -> tuple[np.ndarray, int]:
        """``(view(), start)`` read together: what a reader in another thread should use."""
        return self._pub

    def since(self, index: int) -> np.ndarray:
        """The rows from absolute ``index`` (clipped to :attr:`start`) to the end, a view."""
        rows, start = self._pub
        return rows[max(0, int(index) - start):]

    def __getitem__(self, index: int):
        """The row at absolute ``index`` (``start <= index < end``)."""
        rows, start = self._pub
        i = int(index) - start
        if not 0 <= i < len(rows):
            raise IndexError(f"row {index} is not kept (rows {start}..{start + len(rows) - 1})")
        return rows[i]

    def append(self, row) -> None:
        """Append one row."""
        self._room(1)
        self._buf[self._off + self._n] = row
        self._n += 1
        self._bound()
        self._publish()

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
        self._publish()

    def drop_before(self, index: int) -> None:
        """Forget the rows before absolute ``index`` (no-op for rows already gone)."""
        k = min(max(0, int(index) - self.start), self._n)
        self._off += k
        self._n -= k
        self.start += k
        self._publish()

    def _bound(self) -> None:
        if self.keep is not None and self._n > 2 * self.keep:
            self.drop_before(self.end - self.keep)

    def _room(self, k: int) -> None:
        """Make room for ``k`` more rows in a new buffer — as large as the old one when the
        dropped rows make room, else twice as large.  Kept rows are never moved in place, so
        a view taken by a reader in another thread stays valid while a writer appends."""
        if self._off + self._n + k <= len(self._buf):
            return
        need = self._n + k
        size = len(self._buf) if need <= len(self._buf) // 2 + 1 else \
            max(2 * len(self._buf), need)
        fresh = np.zeros((size,) + self.row_shape, dtype=self.dtype)
        fresh[: self._n] = self._buf[self._off: self._off + self._n]
        self._buf, self._off = fresh, 0


class Record(Sequence):
    """Python objects appended at the end, indexed from the stream's start, the oldest dropped
    beyond ``keep`` (the sections, dances or figures of a long live run).

    ``len()`` counts every object appended; ``record[i]`` is the object of absolute index
    ``i`` (``start <= i < len``; negative indices count from the end; a slice gives the kept
    objects in its range); iteration runs over the objects kept.  ``keep=None`` keeps
    everything.
    """

    def __init__(self, keep: int | None = None):
        if keep is not None and keep < 1:
            raise ValueError("keep must be >= 1 (or None)")
        self.keep = keep
        self._items: list = []
        self.start = 0

    def append(self, item) -> None:
        self._items.append(item)
        if self.keep is not None and len(self._items) > 2 * self.keep:
            cut = len(self._items) - self.keep
            # a new list (not del in place): a reader iterating the old one is not disturbed
            self._items = self._items[cut:]
            self.start += cut

    def __len__(self) -> int:
        return self.start + len(self._items)

    def __getitem__(self, index):
        if isinstance(index, slice):  # the kept objects in that range
            return [self[i] for i in range(*index.indices(len(self))) if i >= self.start]
        i = int(index)
        if i < 0:
            i += len(self)
        j = i - self.start
        if not 0 <= j < len(self._items):
            raise IndexError(f"item {index} is not kept (items {self.start}..{len(self) - 1})")
        return self._items[j]

    def __iter__(self):
        return iter(list(self._items))

    def kept(self) -> list:
        """The objects kept, oldest first."""
        return list(self._items)
