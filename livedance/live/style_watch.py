"""The style of each live section: a provisional one at once, decided in its first seconds,
then re-checked.

As soon as the music gate has opened and a few beats are heard, a *provisional* style comes
from the tempo and meter of those beats and the little music heard (:meth:`StyleWatch.
provisional`: the classifier's rhythm term weighed up), so the dancer can start within a few
seconds; the first full window then confirms or changes it.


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
        Its ``classify(mfcc, beats, beat_in_bar, rhythm_weight, rhythm)`` judges a window.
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
    provisional_beats : int
        Beats of a section heard before its provisional style (>= 2: the tempo needs an
        interval; not before the music gate opened).
    provisional_weight : float
        Weight of the rhythm term in the provisional style (tempo and meter lead).

    Attributes
    ----------
    mfcc : History, rows (39,)
        The MFCC frames a future window may need, indexed from :attr:`origin`.
    origin : float
        Stream time (s) of MFCC frame 0 (where the features started afresh).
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
                 settle_seconds: float = 5.0, provisional_beats: int = 3,
                 provisional_weight: float = 8.0):
        self.model, self.fps = model, float(fps)
        self.style_seconds, self.recheck_seconds = float(style_seconds), float(recheck_seconds)
        self.switch_confidence, self.switch_windows = float(switch_confidence), int(switch_windows)
        self.rhythm_weight, self.settle_seconds = float(rhythm_weight), float(settle_seconds)
        self.provisional_beats = int(provisional_beats)
        self.provisional_weight = float(provisional_weight)
        self.reset()

    def reset(self) -> None:
        self.mfcc = History((39,), dtype=np.float64, capacity=4096)
        self.origin = 0.0
        self.style, self.confidence = "", 0.0
        self.switches: Record = Record(256)  # (window end s, style), the last 256+ kept
        self.judged = float("nan")

    def restart(self, origin: float) -> None:
        """The features start afresh at stream time ``origin`` (s): frame 0 is there."""
        self.mfcc.clear()
        self.origin = float(origin)

    def add(self, frames: np.ndarray) -> None:
        """Keep new MFCC frames ``(k, 39)``."""
        self.mfcc.extend(frames)

    def _frames(self, a_s: float, e_s: float) -> np.ndarray:
        """The MFCC frames between stream times ``a_s`` and ``e_s`` (s)."""
        fr = self.fps
        a = int(round((a_s - self.origin) * fr))
        e = int(round((e_s - self.origin) * fr))
        return self.mfcc.since(a)[: max(0, e - max(a, self.mfcc.start))]

    def provisional_time(self, s: Section, beats: np.ndarray, margin: float) -> float | None:
        """When section ``s`` may take its provisional style: its ``provisional_beats``-th beat
        plus ``margin`` (beats up to then are reported whatever the blocks), and not before
        the music gate opened; ``None`` while that beat is not heard."""
        if s.style:
            return None
        return self.first_beats_time(s, beats, margin)

    def first_beats_time(self, s: Section, beats: np.ndarray, margin: float) -> float | None:
        """Section ``s``'s ``provisional_beats``-th beat plus ``margin``, not before the music
        gate opened (``None`` before): when the first beats of its music are known (a given
        style's octave is decided then)."""
        if not np.isfinite(s.music_from):
            return None
        b = beats[(beats >= s.heard_from) & (beats <= s.end)]
        if len(b) < self.provisional_beats:
            return None
        return max(float(b[self.provisional_beats - 1]) + margin, s.music_from)

    def provisional(self, s: Section, t: float, beats: np.ndarray, meters: np.ndarray
                    ) -> bool:
        """Give section ``s`` its provisional style at stream time ``t``: the style prior over
        the tempo (the median interval of its beats up to ``t - 0.25 s``) and the tracker's
        meter at the last of them (``meters``, one per beat), weighed ``provisional_weight``,
        with the MFCC frames from its start (from when its music began,
        :attr:`Section.heard_from`).  Returns whether a style was set."""
        m = np.flatnonzero((beats >= s.heard_from) & (beats <= t - 0.25))
        M = self._frames(max(s.heard_from, self.origin), t - 0.25)
        if len(m) < max(self.provisional_beats, 2) or len(M) < 10:
            return False
        bpm = 60.0 / max(float(np.median(np.diff(beats[m]))), 1e-3)
        st, conf = self.model.classify(M, rhythm_weight=self.provisional_weight,
                                       rhythm=(int(meters[m[-1]]), bpm))
        s.style, s.confidence, s.provisional = st, conf, True
        self.style, self.confidence = st, conf
        self.switches.append((t, st))
        return True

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
        first window sets the section's style (returns ``"first"``), or changes a provisional
        one it disagrees with (``"switch"``); a later one votes, and returns ``"switch"`` when
        the votes change it; otherwise ``None``.
        """
        fr = self.fps
        s.checks += 1
        M = self._frames(w - self.style_seconds, w)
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
        if s.provisional:  # the first full window rules on the provisional style
            s.provisional = False
            if st == s.style:
                s.confidence = conf
                return None
            s.style, s.confidence, s.votes, s.candidate = st, conf, 0, ""
            self.switches.append((w, st))
            return "switch"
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
            if not current.style:
                keep = min(keep, current.start)
        self.mfcc.drop_before(int((keep - self.origin) * self.fps))
