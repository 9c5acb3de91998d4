"""The live engine as a :class:`~livedance.frames.FrameSource` for the player.

:class:`EngineSource` pulls audio blocks from a source (a
:class:`~livedance.audio.live.LiveInput` or :class:`~livedance.audio.live.ReplayAsLive`) into a
:class:`~livedance.live.engine.LiveEngine` until the frame the player asks for exists, and keeps
the last ``keep`` frames for the player's catch-up, and the time the engine took on each of the
last ``keep_costs`` blocks (:meth:`cost`).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Iterator

import numpy as np

from livedance.frames import Frame, StopPlayback
from livedance.live.engine import SR, LiveEngine

__all__ = ["EngineSource"]


class EngineSource:
    """Frames of ``engine`` fed from ``blocks`` (an iterator of mono blocks at the engine's
    rate).  ``n_frames`` is ``None`` (the end is not known in advance): when the blocks run
    out the remaining frames are served and then :class:`~livedance.frames.StopPlayback` ends
    the player.  ``keep``: frames kept for the player's catch-up (older ones are dropped);
    ``keep_costs``: blocks whose processing time (s) is kept for :meth:`cost`."""

    def __init__(self, engine: LiveEngine, blocks: Iterator[np.ndarray], keep: int = 600,
                 keep_costs: int = 16384):
        self.engine, self.blocks = engine, iter(blocks)
        self.costs: deque[float] = deque(maxlen=int(keep_costs))
        self.block_seconds = 0.0  # the length of the last block fed, s
        self.fps, self.t0, self.n_frames = engine.fps, 0.0, None
        self.skeleton = engine.skeleton
        self._frames: deque[Frame] = deque(maxlen=keep)
        self._next = 0  # index of the next frame the engine will produce
        self._done = False

    def _add(self, frames: list[Frame]) -> None:
        self._frames.extend(frames)
        self._next += len(frames)

    def frame(self, i: int) -> Frame:
        while self._next <= i:
            if self._done:
                raise StopPlayback("the audio has ended")
            try:
                block = next(self.blocks)
            except StopIteration:
                self._done = True
                self._add(self.engine.finish())
                continue
            t = time.perf_counter()
            frames = self.engine.process_online(block)
            self.costs.append(time.perf_counter() - t)
            self.block_seconds = len(block) / SR
            self._add(frames)
        first = self._next - len(self._frames)
        if i < first:
            raise IndexError(f"frame {i} is no longer kept (oldest {first})")
        return self._frames[i - first]

    def cost(self, q: float) -> float:
        """The ``q``-th percentile of the engine's time per block over the recent blocks (s;
        ``nan`` before the first)."""
        return float(np.percentile(self.costs, q)) if self.costs else float("nan")
