"""A status line for the performer: what the dancer hears and does, as it happens.

:class:`StatusLine` is a sink like the others.  On a terminal it keeps one line up to date
(rewritten a few times a second: time, tempo, the beat in the bar, the figure, the style); on
any stream it also writes a line per *event* — the style decided or changed, a pause (the
dancer standing, no beat), the music back — so that a log of a show says what happened when.
"""

from __future__ import annotations

import sys
from typing import TextIO

import numpy as np

from livedance.data.corpus import STYLES as STYLE_NAMES
from livedance.frames import Frame
from livedance.sinks.base import Sink


class StatusLine(Sink):
    """``stream``: where to write (stderr); ``interval``: seconds of frame time between two
    updates of the terminal line; ``tty``: rewrite a line in place (default: whether
    ``stream`` is a terminal)."""

    name = "status"

    def __init__(self, stream: TextIO | None = None, interval: float = 0.25,
                 tty: bool | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.interval = float(interval)
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty()) if tty is None and isatty is not None else bool(tty)
        self.events: list[str] = []
        self._style = ""
        self._music: bool | None = None
        self._heard = False  # a beat has been heard
        self._last_t = -np.inf
        self._width = 0

    def _event(self, frame: Frame, text: str) -> None:
        line = f"{frame.time_s:7.1f} s  {text}"
        self.events.append(line)
        if self.tty and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self._width = 0
        self.stream.write(line + "\n")
        self.stream.flush()

    def send(self, frame: Frame) -> None:
        music = bool(frame.beat >= 0 and frame.bpm > 0)
        if frame.style and frame.style != self._style:
            what = "style" if not self._style else "style changes to"
            self._event(frame, f"{what} {frame.style} ({STYLE_NAMES.get(frame.style, '?')})")
            self._style = frame.style
        if self._music is not None and music != self._music:
            if music:
                self._event(frame, "the beat is back" if self._heard else "beat found")
            else:
                self._event(frame, "no beat: standing")
        self._heard |= music
        self._music = music
        if not self.tty or frame.time_s - self._last_t < self.interval:
            return
        self._last_t = frame.time_s
        if music:
            k = max(1, int(frame.beat_in_bar))
            bar = "".join("●" if i == k else "○" for i in range(1, max(frame.meter, k) + 1))
            text = (f"{frame.time_s:7.1f} s  {frame.bpm:5.1f} BPM  {bar}  "
                    f"{frame.label or 'standing':8s} {frame.style or '-'}")
        else:
            text = f"{frame.time_s:7.1f} s  listening…  {frame.label or 'standing'}"
        pad = max(0, self._width - len(text))
        self.stream.write("\r" + text + " " * pad)
        self.stream.flush()
        self._width = len(text)

    def close(self) -> None:
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0
