"""The style of each live section: decided from its first seconds, then re-checked.

Each section's first ``style_seconds`` of MFCC frames (with the rhythm of the beats heard in
them, the tracker's first ``settle_seconds`` of a section left out) decide its style; then every
``recheck_seconds`` the last ``style_seconds`` are classified again, and after
``switch_windows`` confident (``switch_confidence``) votes in a row for another style the dance
changes (a DJ mixing from a cha-cha into a waltz).  The windows are fixed in stream time, so a
decision never depends on how the stream was cut into blocks.
"""

from __future__ import annotations

import numpy as np

from livedance.history import History, Record
from livedance.live.sections import Section

__all__ = ["StyleWatch"]


class StyleWatch:
    """Style windows over the MFCC stream, and the votes that change a section's style.

    Parameters
    ----------
    model : DanceModel
        Its ``classify(mfcc, beats, beat_in_bar, rhythm_weight)`` judges a window.
    fps : float
        MFCC frames per second (the extractor's real rate: 99.77 at 22.05 kHz).
    style_seconds, recheck_seconds : float
        Window length; re-check period (0: never).
    switch_confidence : float
        A re-check votes for another style when its confidence is at least this.
    switch_windows : int
        That many votes in a row change the style.
    rhythm_weight : float
        Weight of the classifier's tempo-and-meter term.
    settle_seconds : float
        A section's first seconds of beats (the tracker still locking on) stay out of it.

    Attributes
    ----------
    mfcc : History, rows (39,)
        The MFCC frames a future window may need.
    style, confidence : str, float
        The latest window's verdict.
    switches : list of (float, str)
        Every style decision: ``(window end, s; style)``.
    judged : float
        End (s) of the last window classified (``nan`` before the first).
    """

    def __init__(self, model, fps: float, style_seconds: float = 8.0,
                 recheck_seconds: float = 16.0, switch_confidence: float = 0.8,
                 switch_windows: int = 2, rhythm_weight: float = 2.0,
                 settle_seconds: float = 5.0):
        self.model, self.fps = model, float(fps)
        self.style_seconds, self.recheck_seconds = float(style_seconds), float(recheck_seconds)
        self.switch_confidence, self.switch_windows = float(switch_confidence), int(switch_windows)
        self.rhythm_weight, self.settle_seconds = float(rhythm_weight), float(settle_seconds)
        self.reset()

    def reset(self) -> None:
        self.mfcc = History((39,), dtype=np.float64, capacity=4096)
        self.style, self.confidence = "", 0.0
        self.switches: Record = Record(256)  # (window end s, style), the last 256+ kept
        self.judged = float("nan")

    def add(self, frames: np.ndarray) -> None:
        """Keep new MFCC frames ``(k, 39)``."""
        self.mfcc.extend(frames)

    def window_end(self, s: Section) -> float | None:
        """End (s) of section ``s``'s next style window, or ``None`` when it has no more."""
        k = s.checks
        if k > 0 and (self.recheck_seconds <= 0 or not s.style):
            return None
        w = s.start + self.style_seconds + k * self.recheck_seconds
        return None if w + 1.0 > s.end else w

    def judge(self, s: Section, w: float, beats: np.ndarray, beat_in_bar: np.ndarray
              ) -> str | None:
        """Classify the window ``[w - style_seconds, w]`` of section ``s``.

        ``beats``/``beat_in_bar``: the beats reported so far and their bar positions.  The
        first window sets the section's style (returns ``"first"``); a later one votes, and
        returns ``"switch"`` when the votes change it; otherwise ``None``.
        """
        fr = self.fps
        a = int(round((w - self.style_seconds) * fr))
        e = int(round(w * fr))
        s.checks += 1
        M = self.mfcc.since(a)[: max(0, e - max(a, self.mfcc.start))]
        if len(M) < 0.9 * self.style_seconds * fr:
            return None
        b = beats
        m = (b >= max(w - self.style_seconds, s.start + self.settle_seconds)) & (b <= w)
        bb, bib = b[m], np.asarray(beat_in_bar[: len(b)])[m]
        st, conf = self.model.classify(M, bb if len(bb) >= 4 else None,
                                       bib if len(bb) >= 4 else None, self.rhythm_weight)
        self.style, self.confidence, self.judged = st, conf, w
        if not s.style:
            s.style, s.confidence = st, conf
            self.switches.append((w, st))
            return "first"
        if st != s.style and conf >= self.switch_confidence:
            s.votes = s.votes + 1 if st == s.candidate else 1
            s.candidate = st
        else:
            s.votes, s.candidate = 0, ""
        if s.votes >= self.switch_windows:
            s.style, s.confidence, s.votes, s.candidate = st, conf, 0, ""
            self.switches.append((w, st))
            return "switch"
        return None

    def trim(self, now: float, current: Section | None) -> None:
        """Forget the MFCC frames no future window needs (``now``: the analysed time;
        ``current``: the section the decisions are at, if any)."""
        keep = now - self.style_seconds - 2.0
        if current is not None:
            w = self.window_end(current)
            if w is not None:
                keep = min(keep, w - self.style_seconds)
        self.mfcc.drop_before(int(keep * self.fps))
