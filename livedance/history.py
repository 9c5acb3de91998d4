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

from collections import deque
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

__all__ = ["Held", "History", "Record", "footprint"]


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
        """Forget the rows before absolute ``index`` (no-op for rows already gone).  When the
        rows kept fill less than a quarter of the buffer, they move to a smaller one (at
        least ``capacity`` rows), so that a history that has shrunk holds little memory."""
        k = min(max(0, int(index) - self.start), self._n)
        if k == 0:
            return
        self._off += k
        self._n -= k
        self.start += k
        if len(self._buf) > max(self.capacity, 4 * self._n):
            fresh = np.zeros((max(self.capacity, 2 * self._n),) + self.row_shape,
                             dtype=self.dtype)
            fresh[: self._n] = self._buf[self._off: self._off + self._n]
            self._buf, self._off = fresh, 0
        self._publish()

    @property
    def nbytes(self) -> int:
        """Bytes of the buffer the rows are kept in."""
        return self._buf.nbytes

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


class Held(NamedTuple):
    """One path of :func:`footprint`: the values held there (a :class:`History`'s buffer,
    room for more included), the most it can hold by construction (``None``: no bound of its
    own), and the values kept in it (a :class:`History`'s rows alone: its buffer may be up to
    four times larger, by how it grew and shrank, for the same rows)."""

    size: int
    cap: int | None
    kept: int = 0


def footprint(root, skip=()) -> dict[str, Held]:
    """What a stage keeps: the size of every container reachable from ``root``.

    Walks the attributes of ``root`` and of every ``livedance`` object reachable from it
    (through attributes, lists, tuples, dicts, deques, sets, :class:`Record` s and
    :class:`History` s), and gives each container's size: a :class:`History`'s buffer (its
    rows times their values, and the room for more), a :class:`Record`'s objects kept, a
    list's (tuple's, dict's…) items, an array's values (a view's are its base's).  Objects in
    ``skip`` (e.g. a model, shared and constant), and what they hold, are not counted.

    Parameters
    ----------
    root : object
    skip : iterable of object
        Objects not to walk into.

    Returns
    -------
    dict of str to Held
        ``{path: Held(size, cap)}``, the path of attributes from ``root`` (``"log.times"``;
        the shortest); the elements of a container share one path
        (``"choreography.dances[*].pushes"``) and the largest size among them.  ``cap`` is
        the bound a history, record or deque has by construction (its ``keep`` or
        ``maxlen``), else ``None``: a test that feeds a stream for long and compares the
        sizes of the others finds a history that grows with it.  The sum of the sizes is a
        rough measure of what the stage holds.
    """
    out: dict[str, Held] = {}
    seen: set[int] = set()
    _walk([("", o) for o in skip], seen, {})  # what the skipped objects hold is theirs
    _walk([("", root)], seen, out)
    return out


def _walk(todo: list, seen: set, out: dict) -> None:
    """:func:`footprint`'s walk (breadth first) from ``todo`` (``(path, object)`` pairs),
    past the objects ``seen``."""
    def note(path: str, n: int, cap: int | None = None, kept: int | None = None) -> None:
        kept = n if kept is None else kept
        old = out.get(path)
        if old is not None:
            n, kept = max(n, old.size), max(kept, old.kept)
            cap = None if cap is None or old.cap is None else max(cap, old.cap)
        out[path] = Held(int(n), cap, int(kept))

    queue = deque(todo)
    while queue:
        path, obj = queue.popleft()
        if id(obj) in seen or obj is None or isinstance(obj, (str, bytes, int, float, bool)):
            continue
        seen.add(id(obj))
        if isinstance(obj, History):
            row = int(np.prod(obj.row_shape, dtype=np.int64))
            cap = None if obj.keep is None else max(obj.capacity, 4 * obj.keep + 2) * row
            note(path, obj._buf.size, cap, len(obj) * row)
            seen.add(id(obj._buf))  # its views count nothing more
            rows = obj.view()
            if rows.dtype == object:
                queue += [(path + "[*]", x) for x in rows.ravel()]
        elif isinstance(obj, np.ndarray):
            if isinstance(obj.base, np.ndarray):
                queue.append((path, obj.base))
            else:
                note(path, obj.size)
            if obj.dtype == object:
                queue += [(path + "[*]", x) for x in obj.ravel()]
        elif isinstance(obj, Record):
            note(path, len(obj.kept()), None if obj.keep is None else 2 * obj.keep)
            queue += [(path + "[*]", x) for x in obj.kept()]
        elif isinstance(obj, dict):
            note(path, len(obj))
            queue += [(path + "[*]", x) for x in obj.values()]
        elif isinstance(obj, deque):
            note(path, len(obj), obj.maxlen)
            queue += [(path + "[*]", x) for x in list(obj)]
        elif isinstance(obj, (list, tuple, set, frozenset)):
            note(path, len(obj))
            queue += [(path + "[*]", x) for x in list(obj)]
        elif type(obj).__module__.split(".")[0] == "livedance" and hasattr(obj, "__dict__"):
            queue += [(f"{path}.{k}" if path else k, v) for k, v in vars(obj).items()]
