"""The dance clock: the beat position of each output frame, locked to the tracked beats.

The output frames of time ``t`` read the beats usable at ``t + read_ahead`` (those the analysis
has passed by :attr:`DanceClock.BEAT_MARGIN`) of ``t``'s own section:

* between two usable beats (the analysis reads ahead), the least-squares line through the two
  beats either side of ``t`` (averaging the tracker's ±20 ms jitter; a beat it missed bends only
  the beats around it);
* past the last one, the line through the last ``fit_beats`` beats (2: the last beat interval),
  extrapolated — a longer fit lags behind tempo changes (``bench/live_tempo.py``).

The clock then runs at that line's rate and is eased onto it with time constant ``ease``, so it
never jumps nor runs backwards within a section; a new section starts it afresh on its beats.
Everything depends on the beats only, so :class:`DanceClock` can be driven with beat times
alone.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from livedance.history import History

__all__ = ["DanceClock", "index_lines"]


def index_lines(times: np.ndarray, win: np.ndarray, mask: np.ndarray, offset: int = 0
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares lines of beat index against time, one per row of windows.

    Parameters
    ----------
    times : ndarray, shape (n,)
        Beat times, s, of beats ``offset .. offset + n - 1``.
    win : ndarray of int, shape (k, W)
        Beat indices (one window per row).
    mask : ndarray of bool, shape (k, W)
        Which of them count.
    offset : int
        Index of ``times[0]``.

    Returns
    -------
    intercept, slope : ndarray, shape (k,)
        The line ``index = intercept + slope · t`` (slope in beats per s).
    ok : ndarray of bool, shape (k,)
        Whether the row had two distinct times (else slope 0).
    """
    w = mask.astype(float)
    tb = times[np.minimum(np.maximum(win - offset, 0), len(times) - 1)] * w
    ib = win * w
    m, st, si = w.sum(1), tb.sum(1), ib.sum(1)
    var = m * (tb * tb).sum(1) - st * st
    ok = var > 1e-12
    slope = np.where(ok, (m * (tb * ib).sum(1) - st * si) / np.where(ok, var, 1.0), 0.0)
    return (si - slope * st) / np.maximum(m, 1.0), slope, ok


class DanceClock:
    """Beat positions of output frames from a stream's beats (see the module docstring).

    Parameters
    ----------
    beats : History
        The beat times (s) as they are reported (read, never written), indexed from the
        stream's first beat; old ones may be dropped.
    heard : History, optional
        When each of them was known to be a beat (s; kept in step with ``beats``, never
        decreasing; :attr:`BeatLog.heard <livedance.live.beatlog.BeatLog.heard>`): the clock
        of output time ``t`` uses a beat once the analysis has passed this by
        :attr:`BEAT_MARGIN` at ``t + read_ahead``.  Default: the beat times themselves.
    section_starts : callable
        ``() -> (ndarray (m,), int)``: the start times (s) of the sections kept and the index
        of the first of them; a beat belongs to the last section started at or before it.
    keep : int
        Beats' fits kept.
    fps : float
        Output frame rate, Hz.
    read_ahead : float
        Seconds the analysis runs ahead of the output.
    ease : float
        Seconds over which the clock catches up with a new beat.
    fit_beats : int
        Beats in the line extrapolated past the last usable beat (without ``lock``).
    lock : tuple of (float, float, float, int), optional
        Follow the beats with a phase-locked loop instead: ``(phase_gain, tempo_gain,
        tolerance, hold)``.  Each beat's time is predicted one period after the last; a beat
        within ``tolerance`` periods of the prediction moves the phase by ``phase_gain`` and
        the period by ``tempo_gain`` of the difference; a beat further off is not followed
        (the phase holds) unless ``hold`` beats in a row agree on a new phase, which the loop
        then takes.  The lines past the last beat and between heard beats go through the
        loop's beat times.

    Attributes
    ----------
    beat : float
        The clock's position at the last frame (``nan`` before a section's first two beats).
    section : int
        The section whose beats it follows (-1: none yet).
    """

    #: a beat is used by the clock of output time ``t`` once the analysis has passed its time
    #: by this much at ``t + read_ahead`` (the tracker reports a beat a few ms after it)
    BEAT_MARGIN = 0.25

    def __init__(self, beats: History, section_starts: Callable[[], tuple[np.ndarray, int]],
                 fps: float = 60.0, read_ahead: float = 0.0, ease: float = 0.4,
                 fit_beats: int = 2, keep: int = 1024,
                 lock: tuple[float, float, float, int] | None = None,
                 heard: History | None = None):
        self.beats, self.section_starts = beats, section_starts
        self.heard = heard
        self.fps, self.read_ahead, self.ease = float(fps), float(read_ahead), float(ease)
        self.fit_beats, self.keep = int(fit_beats), int(keep)
        self.lock = None if lock is None else (float(lock[0]), float(lock[1]), float(lock[2]),
                                               int(lock[3]))
        self.reset()

    def reset(self) -> None:
        self.beat = float("nan")
        self.section = -1
        # the line fit ending at each beat, computed once per new beat (see fits)
        k = self.keep
        self._inter = History(dtype=np.float64, keep=k)
        self._slope = History(dtype=np.float64, keep=k)
        self._sec = History(dtype=np.int64, keep=k)  # the section of each beat
        self._floor = History(dtype=np.int64, keep=k)  # the first beat of that section
        self._tau = History(dtype=np.float64, keep=k)  # the loop's time of each beat (lock)
        self._pll = None  # (section, beat time, period, beats off in a row, their offset)

    def fits(self) -> tuple[np.ndarray, np.ndarray, int]:
        """Per beat ``j``: intercept and slope (beats per s) of the least-squares line through
        the beats ``max(first of its section, j - fit_beats + 1) .. j`` (index against time),
        computed once per new beat; returns the kept ``(intercepts, slopes, index of the
        first)``."""
        times, b0 = self.beats.snapshot()
        n, have = b0 + len(times), self._slope.end
        if n > have:
            W = self.fit_beats
            jj = np.arange(have, n)
            starts, s0 = self.section_starts()
            new = times[have - b0:]
            sec = np.maximum(np.searchsorted(starts, new, side="right") - 1, 0) + s0 \
                if len(starts) else np.zeros(n - have, dtype=int)
            first = b0 + np.searchsorted(times, starts, side="left") if len(starts) else \
                np.zeros(1, dtype=int)
            floor = np.maximum(first[sec - s0], b0) if len(starts) else \
                np.full(n - have, b0, dtype=int)
            if self.lock is None:
                win = jj[:, None] + np.arange(1 - W, 1)[None, :]  # (k, W) beat indices
                inter, slope, _ = index_lines(times, win, win >= floor[:, None], b0)
            else:
                inter, slope = self._locked(jj, new, sec)
            self._inter.extend(inter)
            self._slope.extend(slope)
            self._sec.extend(sec)
            self._floor.extend(floor)
        return self._inter.view(), self._slope.view(), self._slope.start

    def _locked(self, jj: np.ndarray, t: np.ndarray, sec: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """The phase-locked loop over new beats ``jj`` at times ``t`` of sections ``sec``:
        each beat's line ``(intercept, slope)`` through the loop's time of it."""
        a, b, tol, hold = self.lock
        inter, slope = np.empty(len(jj)), np.empty(len(jj))
        st = self._pll  # (section, loop time, period, beats off in a row, recent beat times)
        for i, (j, tj, sj) in enumerate(zip(jj.tolist(), t.tolist(), sec.tolist(),
                                            strict=True)):
            if st is None or st[0] != sj:  # a section's first beat: no period yet
                st = (sj, tj, 0.0, 0, (tj,))
                tau, per = st[1], st[2]
            else:
                _, tau, per, off, recent = st
                recent = (recent + (tj,))[-(hold + 1):]
                if per <= 0:  # a section's second beat: the first interval
                    st = (sj, tj, tj - recent[-2], 0, recent)
                else:
                    pred = tau + per
                    e = tj - pred
                    if abs(e) <= tol * per:
                        st = (sj, pred + a * e, per + b * e, 0, recent)
                    else:
                        d = np.diff(recent)
                        if off + 1 >= hold and len(d) >= hold and d.min() > 0 and \
                                d.max() <= (1.0 + tol) * d.min():
                            # the last beats agree among themselves on another phase and
                            # tempo: lock onto them
                            st = (sj, tj, float(np.mean(d)), 0, recent)
                        else:  # hold the phase on the prediction
                            st = (sj, pred, per, off + 1, recent)
            tau, per = st[1], st[2]
            self._tau.append(tau)
            slope[i] = 1.0 / per if per > 0 else 0.0
            inter[i] = j - tau * slope[i]
        self._pll = st
        return inter, slope

    def position(self, j: int, t: float) -> float:
        """Beat position at time ``t`` (s) on the line fit ending at beat ``j``, or ``j``
        itself when beat ``j`` has no fit."""
        inter, slope, f0 = self.fits()
        return inter[j - f0] + slope[j - f0] * t if f0 <= j < f0 + len(slope) else j

    def target(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where the beats put output times ``t (n,)`` s: beat position ``(n,)`` (``nan``
        before two beats of a section), tempo ``(n,)`` BPM and the section followed
        ``(n,)`` (-1: none)."""
        b, b0 = self.beats.snapshot()
        n = b0 + len(b)  # beats reported (the first b0 forgotten)
        nan = np.full(len(t), np.nan)
        if len(b) < 2:
            return nan, nan, np.full(len(t), -1)
        h = b if self.heard is None else self.heard.view()[: len(b)]
        k = b0 + np.searchsorted(h, t + self.read_ahead - self.BEAT_MARGIN, side="right")
        starts, _ = self.section_starts()
        if len(starts) > 1:  # not the next section's beats (read ahead past its start)
            nxt = np.searchsorted(starts, t, side="right")
            first = np.append(b0 + np.searchsorted(b, starts, side="left"), n)
            k = np.minimum(k, first[np.minimum(nxt, len(starts))])
        j = np.minimum(np.maximum(k - 1, b0), n - 1)
        inter, slope, f0 = self.fits()
        jf = j - f0
        floor = self._floor.view()[jf]
        pos, rate = inter[jf] + slope[jf] * t, slope[jf]
        # inside the heard beats: the local line through beats i-1 .. i+2 (i: at or before t)
        i = b0 + np.searchsorted(b, t, side="right") - 1
        inside = (i >= floor) & (i + 1 <= k - 1)
        if inside.any():
            win = i[inside, None] + np.arange(-1, 3)[None, :]
            bt, t0 = (b, b0) if self.lock is None else self._tau.snapshot()
            li, ls, good = index_lines(bt, win, (win >= floor[inside, None])
                                       & (win <= (k[inside] - 1)[:, None]), t0)
            ii = np.flatnonzero(inside)[good]
            rate = rate.copy()
            pos[ii] = li[good] + ls[good] * t[ii]
            rate[ii] = ls[good]
        ok = (k >= 1) & (j - floor >= 1) & (rate > 0)
        sec = np.where(k >= 1, self._sec.view()[jf], -1)
        return np.where(ok, pos, np.nan), np.where(ok, 60.0 * rate, np.nan), sec

    def advance(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The clock at the next output times ``t (n,)`` s: beat position ``(n,)`` (``nan``
        where no beat is followed), tempo ``(n,)`` BPM and section ``(n,)``."""
        target, tempo, sec = self.target(t)
        dt = 1.0 / self.fps
        g = 1.0 - np.exp(-dt / self.ease)
        clock = np.empty(len(t))
        cb, csec = self.beat, self.section
        rates = (dt * tempo / 60.0).tolist()
        for i, (tb, si) in enumerate(zip(target.tolist(), sec.tolist(), strict=True)):
            if not np.isfinite(tb):  # a few flops per output frame (60/s)
                clock[i] = np.nan
                continue
            if not np.isfinite(cb) or si != csec:
                cb, csec = tb, si  # a new section: the clock starts on its beats
            else:
                pred = cb + rates[i]
                cb = max(cb, pred + g * (tb - pred))
            clock[i] = cb
        self.beat, self.section = cb, csec
        return clock, tempo, sec
