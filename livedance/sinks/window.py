"""The mannequin window as a streaming sink (:class:`~livedance.sinks.render.AvatarWindow`)."""

from __future__ import annotations

from livedance.data.corpus import display_label
from livedance.frames import Frame, StopPlayback
from livedance.sinks.base import Sink
from livedance.sinks.render.window import AvatarWindow  # (it imports pygame when it opens)


class WindowSink(Sink):
    """Show each frame in a pygame/OpenGL window with a figure/beat caption.

    The window opens in :meth:`open` (a one-line :class:`LivedanceError` without a display);
    closing it (Esc, Q, the close button) raises :class:`StopPlayback` from :meth:`send`.
    """

    name = "window"

    def __init__(self, skeleton, size: tuple[int, int] = (960, 540), title: str = "livedance",
                 caption: bool = True):
        self.skeleton, self.size, self.title, self.caption = skeleton, size, title, caption
        self.win = None
        self._last_t: float | None = None

    def describe(self) -> str:
        return f"window {self.size[0]}x{self.size[1]}"

    def open(self) -> WindowSink:
        if self.win is None:
            self.win = AvatarWindow(self.skeleton.parents, self.skeleton.names, size=self.size,
                                    title=self.title)
        return self

    def send(self, frame: Frame) -> None:
        if self.win is None:
            self.open()
        if not self.win.poll():
            raise StopPlayback
        dt = None if self._last_t is None else max(0.0, frame.time_s - self._last_t)
        self._last_t = frame.time_s
        cap = f"{display_label(frame.label)}   beat {frame.beat_in_bar}" if self.caption else None
        self.win.show(frame.positions, cap, dt=dt)

    def close(self) -> None:
        if self.win is not None:
            self.win.close()
            self.win = None
