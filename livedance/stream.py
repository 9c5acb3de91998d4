"""One protocol for every streaming stage, and the test that streamed equals whole.

After madmom's ``OnlineProcessor``: a stage is fed a stream piece by piece and gives, for each
piece, what became final.  Every streaming stage of livedance (the audio front end, the beat
tracker, the choreographer, the motion stream, the foot planter, the live engine) is a
:class:`Stage`:

* ``process_online(x) -> out`` — feed the next piece of the stream (a block of samples, of
  frames, …); returns the output that became final with it;
* ``finish() -> out`` — the stream has ended: the output held back until now (a stage that
  holds nothing back returns ``None``, the default);
* ``reset()`` — start a new stream;
* ``process(x) -> out`` — the whole-signal form: ``reset()``, ``process_online(x)`` on the
  whole, then ``finish()``, joined.

The contract, stronger than madmom's: **any** way of cutting a stream into pieces gives the
same output as :meth:`Stage.process` on the whole, bit for bit.  :func:`streamed` feeds a
signal in blocks of a given size and :func:`check_streaming` compares that with the
whole-signal form for several block sizes; every stage's tests call it.

A stage with several aligned inputs (the foot planter's poses and lifts) takes them as
separate arguments: ``process_online(angles, lift)``; the helpers pass a ``tuple`` of aligned
arrays that way, cut at the same rows.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["Stage", "blocks", "check_streaming", "identical", "join", "streamed"]


class Stage:
    """Base class of a streaming stage (see the module docstring for the contract).

    Subclasses implement :meth:`process_online` and :meth:`reset`, and :meth:`finish` when
    they hold output back; :meth:`process` follows from them.
    """

    def process_online(self, *x) -> Any:
        """Feed the next piece of the stream; return the output that became final."""
        raise NotImplementedError

    def finish(self) -> Any:
        """End of stream: the output held back so far (``None``: nothing)."""
        return None

    def reset(self) -> None:
        """Forget the stream; the next :meth:`process_online` starts a new one."""
        raise NotImplementedError

    def process(self, *x) -> Any:
        """Whole-signal form: the same output as any block-by-block feeding of ``x``."""
        self.reset()
        return join([self.process_online(*x), self.finish()])


def join(parts: Sequence[Any]) -> Any:
    """Join the outputs of successive calls of a stage into one.

    ``None`` parts are skipped; arrays are concatenated along axis 0, lists added, tuples
    joined element by element.  An all-``None`` sequence joins to ``None``.
    """
    parts = [p for p in parts if p is not None]
    if not parts:
        return None
    first = parts[0]
    if isinstance(first, np.ndarray):
        return np.concatenate(parts, axis=0)
    if isinstance(first, tuple):
        return tuple(join([p[i] for p in parts]) for i in range(len(first)))
    if isinstance(first, list):
        return [v for p in parts for v in p]
    if len(parts) == 1:
        return first
    raise TypeError(f"cannot join stage outputs of type {type(first).__name__}")


def blocks(x: Any, size: int) -> list:
    """``x`` cut into consecutive pieces of ``size`` rows (the last may be shorter).

    ``x``: an array (cut along axis 0), a list, or a tuple of aligned arrays (each cut at the
    same rows; the pieces are tuples).
    """
    if size < 1:
        raise ValueError("block size must be >= 1")
    if isinstance(x, tuple):
        n = len(x[0])
        return [tuple(v[i:i + size] for v in x) for i in range(0, n, size)]
    return [x[i:i + size] for i in range(0, len(x), size)]


def streamed(stage: Stage, x: Any, size: int) -> Any:
    """The output of ``stage`` fed ``x`` in blocks of ``size`` rows, then finished."""
    stage.reset()
    outs = []
    for b in blocks(x, size):
        outs.append(stage.process_online(*b) if isinstance(b, tuple) else
                    stage.process_online(b))
    outs.append(stage.finish())
    return join(outs)


def identical(a: Any, b: Any) -> bool:
    """Whether two stage outputs are the same bit for bit: arrays (shape, dtype and bytes;
    NaN equals NaN), floats, lists and tuples element by element, dataclasses field by
    field (those their equality compares), anything else by ``==``."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.dtype.kind == "O" or b.dtype.kind == "O":
            return a.shape == b.shape and all(identical(u, v) for u, v in zip(a.flat, b.flat))
        return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()
    if isinstance(a, float) and isinstance(b, float):
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and \
            all(identical(u, v) for u, v in zip(a, b))
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            identical(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
            if f.compare)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(identical(a[k], b[k]) for k in a)
    return bool(a == b)


def check_streaming(make: Callable[[], Stage], x: Any, sizes: Sequence[int] = (1, 7, 64, 512),
                    equal: Callable[[Any, Any], bool] = identical) -> dict[int, bool]:
    """Streamed = whole, for each block size: ``{size: equal(streamed, whole)}``.

    ``make()`` builds a fresh stage (each feeding gets its own); the whole-signal output is
    ``make().process(x)``.  Use as ``assert all(check_streaming(...).values())``.
    """
    whole = make().process(*x) if isinstance(x, tuple) else make().process(x)
    return {int(s): equal(streamed(make(), x, int(s)), whole) for s in sizes}
