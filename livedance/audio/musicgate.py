"""Is what is heard music with a beat?  A streaming gate, decided every 0.1 s.

:class:`MusicGate` listens to the evidence the online beat tracker uses — the learned, causal
per-frame beat activation ``a_t = P(beat) + P(downbeat)`` of
:class:`~livedance.audio.activation.BeatActivation` over the onset frames of
:class:`~livedance.audio.onset.OnsetFeatures` (50 frames/s) — and asks whether it pulses
*periodically at a dance tempo*.  Music with a beat makes the activation pulse at the beat
period; speech (syllables at irregular 3–6 Hz), applause (claps at random times), room noise and
a steady tone do not.

The cue is the normalised autocorrelation — the Pearson correlation of the last ``W`` frames
with the ``W`` frames ``l`` earlier — of the compressed activation ``e_t = sqrt(a_t)``,

    r_W(l) = corr(e[t-W+1 .. t], e[t-W+1-l .. t-l]),   l = 60 fps / max_bpm .. 60 fps / min_bpm

(a tempo salience, as in autocorrelation tempo estimators; the square root keeps one loud onset
from dominating).  Every hop of 0.1 s (5 frames) the gate computes, from the last
``comb_window + 2 * 60 / min_bpm`` seconds of activation alone:

* ``salience`` — ``max_l r_W(l)`` over the beat lags (``window``, 1.5 s) and its lag;
* ``comb`` — ``max_l (r_Wc(l) + r_Wc(2 l)) / 2`` (``comb_window``, 2 s): the pulse repeats at
  twice its period too;
* the *held* salience — once open, ``r_W`` at the held beat lag (followed within
  ``lag_tolerance`` frames as the tempo drifts): without the maximum over 41 lags its noise
  floor is near 0, so a quiet passage keeps the gate open while speech or noise closes it;
* ``activity`` — the mean onset flux of the last second (a steady tone has none);
* a pulse outside the beat range: *faster* when ``r`` at a lag below the range reaches
  ``fast_ratio`` of the salience (300-BPM clicks, the leakage pattern of a sine); *slower* when
  ``r`` at twice the lag, beyond the range, exceeds ``r`` at the lag by ``slow_margin``
  (30-BPM clicks read at 60 BPM, every other beat empty).

and decides with hysteresis:

* **open** after ``open_hops`` consecutive hops with activity and no pulse outside the range
  where either ``salience >= open_salience`` at a stable lag (within ``lag_tolerance`` of the
  previous hop) that also repeats (``r_W(2 l) >= repeat_salience``; two claps that happen to
  fall a beat apart do not), or ``comb >= open_comb``;
* **close** after ``close_hops`` consecutive hops where neither holds and the held salience is
  below ``hold_salience`` and the *long* held salience — ``r`` at the held lag over the last
  ``long_window`` s (3 s: more than three periods at 70 BPM, where the 1.5-s window holds
  fewer than two and its correlation wanders) — below ``long_salience`` (or there is no
  activity).  While the gate is open a pulse faster than the range does not close it (a
  cha-cha's eighth notes; such clicks never open it).

The windows reach ``W + l`` frames back (``Wc + 2 l`` for the comb), ~2 s at 120 BPM, and
never before the stream (before it the history is zeros, and speech that starts abruptly after
a pause correlated with them by chance).  While the stream is younger than that, the salience
at lag ``l`` is taken over the ``avail - l`` frames there are, down to ``young_window`` (1 s),
with the stricter ``young_salience``; the comb waits for its whole window.  The gate opens
~2–3 s after music starts and closes ~2–3 s after it stops (``bench/music_gate.py`` measures
it); shorter windows open sooner but let more applause through.  The state is the last
``n_hist_`` frames and a few counters: after a pause the gate is exactly as a fresh one.

Two ways to feed it, with the same arithmetic:

* :meth:`MusicGate.process_online` — audio blocks (mono, at ``sr``), any size: the gate runs
  its own copy of the tracker's front end, fed in fixed 0.1-s chunks, so its decisions do not
  depend on the block size, bit for bit;
* :meth:`MusicGate.process_frames` — the onset frames and activation the online beat tracker
  has already computed (``tracker.onset.process_online(block)``, ``tracker.process_frames(F)``,
  ``tracker.last_activation``): the gate then costs only its own arithmetic.

Each call returns the decisions that became final, a structured array of :data:`DECISION`
(``time`` s, ``music`` bool, ``salience``, ``bpm``), one per hop.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.lib.stride_tricks import as_strided

from livedance.audio.activation import BeatActivation, default_weights_path
from livedance.audio.onset import ANALYSIS_SR, OnsetFeatures
from livedance.stream import Stage

__all__ = ["DECISION", "TRACE", "MusicGate", "beat_note", "music_share"]

#: One decision per hop: ``time`` (s, the end of the audio it heard), ``music`` (the gate is
#: open), ``salience`` (the best normalised autocorrelation of the activation in the beat
#: range, ``[-1, 1]``), ``bpm`` (the held beat tempo while open, else ``nan``)
DECISION = np.dtype([("time", "f8"), ("music", "?"), ("salience", "f4"), ("bpm", "f4")])

HOP_FRAMES = 5  # onset frames per decision (0.1 s at 50 frames/s)
#: what :attr:`MusicGate.trace_` keeps of each hop: its time and decision (as in
#: :data:`DECISION`), the salience and the threshold it had to reach, the tempo of its best
#: lag, and the tests: activity, a pulse faster than the range, and the two ways to open
TRACE = np.dtype([("time", "f8"), ("music", "?"), ("salience", "f4"), ("need", "f4"),
                  ("bpm", "f4"), ("active", "?"), ("fast", "?"), ("by_salience", "?"),
                  ("by_comb", "?")])
TRACE_HOPS = 36000  #: hops :attr:`MusicGate.trace_` keeps (the last hour)
TRACKER_HARM_WINDOW = 20  # OnlineBeatTracker's default harm_window


def music_share(decisions: np.ndarray, skip: float = 0.0) -> float:
    """Share of the decisions after ``skip`` seconds that say music (``nan`` if none)."""
    d = decisions[decisions["time"] >= skip]
    return float(d["music"].mean()) if len(d) else float("nan")


def beat_note(decisions: np.ndarray, skip: float = 3.0, min_share: float = 0.5) -> str | None:
    """The note of ``livedance beats`` / ``classify`` when the input does not sound like music
    with a beat: ``None`` if at least ``min_share`` of the decisions after ``skip`` s say music
    (or there are none: too short to tell), else one line saying how much did."""
    share = music_share(decisions, skip)
    if not share < min_share:  # nan: too short to tell
        return None
    return (f"this does not sound like music with a beat (a steady beat in {100 * share:.0f} % "
            f"of it), so the beats and tempo mean little")


class MusicGate(Stage):
    """Streaming decision "music with a beat, or not", one per 0.1 s (see the module docstring).

    Parameters
    ----------
    sr : int
        Rate of the audio fed to :meth:`process_online`, Hz (resampled to 22050 Hz inside).
    min_bpm, max_bpm : float
        The beat range: periods of ``60 fps / max_bpm`` to ``60 fps / min_bpm`` frames.
    window, comb_window : float
        Correlation windows of the salience and of the comb, s.
    open_salience, open_comb : float
        Thresholds of the two ways to open.
    repeat_salience : float
        ``r`` at twice the salience's lag needed to open by the salience.
    hold_salience : float
        Correlation at the held beat lag that keeps the gate open.
    long_window, long_salience : float
        The long hold: its window (s) and the correlation at the held lag over it that keeps
        the gate open too.
    open_hops, close_hops : int
        Consecutive hops (0.1 s) to open, to close.
    lag_tolerance : int
        Frames the best lag may move between hops and still count as the same tempo.
    min_flux : float
        Mean onset flux (of :class:`~livedance.audio.onset.OnsetFeatures`, column 0) over the
        last second below which nothing is music (steady tones, silence).
    fast_ratio, slow_margin : float
        Tests of a pulse faster than ``max_bpm`` / slower than ``min_bpm`` (module docstring).
    warmup : float
        Seconds at the start of the stream counted as silence (the onset of the stream itself
        is no beat).
    young_window, young_salience : float
        A young stream, whose history does not yet reach ``window + l`` frames back: the
        salience at lag ``l`` is taken over the last ``avail - l`` frames down to
        ``young_window`` s (none below), and opens at ``young_salience`` instead of
        ``open_salience`` while its window is short.  No window ever reaches before the
        stream.
    activation : str or BeatActivation
        The beat activation of the own front end (``"default"``: the shipped causal weights,
        the online tracker's).
    trace : bool
        Keep, per hop, what the decision saw (:attr:`trace_`): why the gate opened when it
        did, or did not open (``bench/music_gate.py --opening``).  Off in the live engine.

    Attributes
    ----------
    fps_ : float
        Onset frames per second (50).
    lag_min_, lag_max_ : int
        The beat lags, frames.
    n_hist_ : int
        Frames of activation history kept.
    trace_ : deque of tuple
        With ``trace``: per hop since :meth:`reset` (the last :data:`TRACE_HOPS`), the
        fields of :data:`TRACE` (:meth:`traced` gives them as an array).
    """

    def __init__(self, sr: int = ANALYSIS_SR, min_bpm: float = 55.0, max_bpm: float = 215.0,
                 window: float = 1.5, comb_window: float = 2.0, open_salience: float = 0.55,
                 open_comb: float = 0.4, repeat_salience: float = 0.4,
                 hold_salience: float = 0.2, long_window: float = 3.0,
                 long_salience: float = 0.3, open_hops: int = 3, close_hops: int = 5,
                 lag_tolerance: int = 2, min_flux: float = 0.8, fast_ratio: float = 0.9,
                 slow_margin: float = 0.2, warmup: float = 0.2, young_window: float = 1.0,
                 young_salience: float = 0.65,
                 activation: str | BeatActivation = "default", trace: bool = False):
        self.sr = int(sr)
        self.min_bpm, self.max_bpm = float(min_bpm), float(max_bpm)
        self.window, self.comb_window = float(window), float(comb_window)
        self.open_salience, self.open_comb = float(open_salience), float(open_comb)
        self.repeat_salience, self.hold_salience = float(repeat_salience), float(hold_salience)
        self.long_window, self.long_salience = float(long_window), float(long_salience)
        self.open_hops, self.close_hops = int(open_hops), int(close_hops)
        self.lag_tolerance = int(lag_tolerance)
        self.min_flux = float(min_flux)
        self.fast_ratio, self.slow_margin = float(fast_ratio), float(slow_margin)
        self.warmup = float(warmup)
        self.young_window, self.young_salience = float(young_window), float(young_salience)
        self.activation = activation
        self.trace = bool(trace)
        if not 0 < min_bpm < max_bpm:
            raise ValueError(f"need 0 < min_bpm < max_bpm, got {min_bpm}, {max_bpm}")
        # the online beat tracker's front end, to the parameter (its harmonic-change window
        # of 20 frames feeds the activation's cues)
        self.onset_ = OnsetFeatures(self.sr, fps=50.0, harm_window=TRACKER_HARM_WINDOW,
                                    bands=True)
        self.act_ = activation if isinstance(activation, BeatActivation) else \
            BeatActivation.load(default_weights_path() if activation == "default" else activation)
        if not self.act_.causal:
            raise ValueError("the music gate needs a causal beat activation")
        fps = self.fps_ = self.onset_.fps
        self.lag_min_ = int(math.ceil(60.0 * fps / self.max_bpm))
        self.lag_max_ = int(math.floor(60.0 * fps / self.min_bpm))
        if self.lag_min_ < 2 or self.lag_max_ <= self.lag_min_:
            raise ValueError(f"beat range {min_bpm:g}-{max_bpm:g} BPM is too wide at {fps:g} fps")
        self.W_ = max(HOP_FRAMES, int(round(self.window * fps)))
        self.Wc_ = max(HOP_FRAMES, int(round(self.comb_window * fps)))
        if self.Wc_ < self.W_:
            raise ValueError("comb_window must be at least window")
        self.L_ = 2 * self.lag_max_  # the comb needs r at twice the longest period
        self.n_hist_ = self.Wc_ + self.L_
        # the long hold's window, as far as the history reaches at the longest period
        self.Wl_ = min(max(self.W_, int(round(self.long_window * fps))),
                       self.n_hist_ - self.lag_max_ - self.lag_tolerance)
        self.Wy_ = min(self.W_, max(HOP_FRAMES, int(round(self.young_window * fps))))
        self.n_flux_ = int(round(fps))  # activity: the last second
        self.warmup_frames_ = int(round(self.warmup * fps))
        # the own front end is fed in fixed chunks of 0.1 s of input samples (the blocking of
        # the caller then changes nothing)
        self.chunk_ = max(1, int(round(self.sr * HOP_FRAMES / fps)))
        self._lags = np.arange(self.lag_min_, self.lag_max_ + 1)
        self._h0 = max(2, self.lag_min_ // 2)  # lags below the beat range: faster than max_bpm
        self._half = np.arange(self._h0, self.lag_min_)
        self._empty = np.zeros(0, dtype=DECISION)
        self._setup_acf()
        self.reset()

    # ------------------------------------------------------------------ streaming
    def reset(self) -> None:
        """Start a new stream."""
        self.onset_.reset()
        self.act_.reset()
        self._samples = np.zeros(0, dtype=np.float32)  # input not yet fed (< one chunk)
        # history of the compressed activation h (row 0) and of h^2 (row 1), and room for
        # their prefix sums
        self._hh = np.zeros((2, self.n_hist_), dtype=np.float64)
        self._c = np.zeros((2, self.n_hist_ + 1), dtype=np.float64)
        self._views()
        self._flux = deque([0.0] * self.n_flux_, maxlen=self.n_flux_)  # the last second's flux
        self._pend_e: list[float] = []  # frames of the hop in progress
        self._pend_f: list[float] = []
        self._frames = 0  # frames taken in
        self._open = False
        self._count_a = self._count_b = self._count_off = 0
        self._prev_lag = -1  # best lag of the previous hop (for the stability of path A)
        self._lag = 0  # held beat lag while open
        self.trace_: deque = deque(maxlen=TRACE_HOPS)

    def traced(self) -> np.ndarray:
        """The hops :attr:`trace_` holds, as a :data:`TRACE` array ``(h,)``."""
        return np.array(list(self.trace_), dtype=TRACE)

    def process_online(self, block: np.ndarray) -> np.ndarray:
        """Feed the next block of audio (mono, at ``sr``, any size); return the decisions that
        became final, :data:`DECISION` ``(k,)``."""
        x = np.asarray(block, dtype=np.float32).reshape(-1)
        buf = np.concatenate([self._samples, x]) if len(self._samples) else x
        n = len(buf) // self.chunk_ * self.chunk_
        out = [self._feed_audio(buf[i:i + self.chunk_]) for i in range(0, n, self.chunk_)]
        self._samples = buf[n:].copy()
        return np.concatenate(out) if out else self._empty

    def finish(self) -> np.ndarray:
        """End of stream: feed the samples held back (less than 0.1 s); return the decisions
        they complete (a hop left incomplete is not decided)."""
        rest, self._samples = self._samples, np.zeros(0, dtype=np.float32)
        return self._feed_audio(rest, last=True)

    def _feed_audio(self, chunk: np.ndarray, last: bool = False) -> np.ndarray:
        F = self.onset_.process_online(chunk)
        if last:  # the front end's held-back frames
            F = np.concatenate([F, self.onset_.finish()])
        if not len(F):
            return self._empty
        P = self.act_.process_online(F)
        return self.process_frames(F, P[:, 0] + P[:, 1])

    def process_frames(self, frames: np.ndarray, activation) -> np.ndarray:
        """Feed the next onset frames and their beat activation; return the decisions that
        became final.

        Parameters
        ----------
        frames : ndarray, shape (k, n_columns)
            Onset frames of :class:`~livedance.audio.onset.OnsetFeatures` (column 0, the
            broadband flux, is used).
        activation : array_like, shape (k,)
            ``P(beat) + P(downbeat)`` of the same frames (e.g. the online tracker's
            ``last_activation`` after its ``process_frames``).

        Returns
        -------
        decisions : ndarray of :data:`DECISION`, shape (h,)
            One per hop of 5 frames completed by these frames.
        """
        n = len(frames)
        if n != len(activation):
            raise ValueError(f"{n} onset frames but {len(activation)} activation values")
        if not n:
            return self._empty
        pe, pf = self._pend_e, self._pend_f
        sqrt = math.sqrt
        acts = activation.tolist() if isinstance(activation, np.ndarray) else activation
        pe += [sqrt(v) if v > 0.0 else 0.0 for v in acts]
        pf += frames[:, 0].tolist()
        out = []
        while len(pe) >= HOP_FRAMES:
            out.append(self._hop(pe[:HOP_FRAMES], pf[:HOP_FRAMES]))
            del pe[:HOP_FRAMES], pf[:HOP_FRAMES]
        return np.array(out, dtype=DECISION) if out else self._empty

    # ------------------------------------------------------------------ one hop
    def _setup_acf(self) -> None:
        """Index arrays of the correlations computed every hop (made once)."""
        L = self.L_
        self._iw = np.array([[1.0 / self.W_], [1.0 / self.Wc_]])
        self._floor = (1e-9 * self.W_) ** 2
        # the lagged window of lag l (rows: salience, comb window) reaches back W + l frames
        self._reach = np.stack([np.arange(L + 1) + self.W_, np.arange(L + 1) + self.Wc_])
        self._split = np.array([0, self.Wc_ - self.W_])

    def _views(self) -> None:
        """Strided views of the history buffers (made once per buffer, :meth:`reset`)."""
        W, Wc, L, n = self.W_, self.Wc_, self.L_, self.n_hist_
        h, c = self._hh[0], self._c
        s8 = h.strides[0]
        # row l: the Wc frames ending l frames back (the last Wc frames are row 0)
        self._Y = as_strided(h[n - Wc:], shape=(L + 1, Wc), strides=(-s8, s8), writeable=False)
        self._x = h[n - Wc:]
        # window sums from the prefix sums c[q, k] = sum(hh[q, :k]): [window, q, lag l] is
        # c[q, n - l] - c[q, n - l - width]
        cs = c.strides
        self._c_end = as_strided(c[:, n:], shape=(2, 2, L + 1), strides=(0, cs[0], -cs[1]),
                                 writeable=False)
        self._c_start = as_strided(
            c[:, n - W:], shape=(2, 2, L + 1), strides=(-(Wc - W) * cs[1], cs[0], -cs[1]),
            writeable=False)

    def _acf(self) -> np.ndarray:
        """``r(l)`` for ``l = 0 .. L``, ``(2, L + 1)``: row 0 over the salience window, row 1
        over the comb window; ``-inf`` where the lagged window reaches before the usable
        stream.  Sums with numpy's own order-fixed reductions (the same bits whatever the
        memory layout); everything from the last ``n_hist_`` frames alone, so the state never
        carries rounding from earlier in a long stream."""
        np.cumsum(self._hh, axis=1, out=self._c[:, 1:])
        S = self._c_end - self._c_start  # (window, h or h^2, lag)
        sy, syy = S[:, 0], S[:, 1]
        sx, sxx = S[:, 0, :1], S[:, 1, :1]  # lag 0: the current window
        part = np.add.reduceat(self._Y * self._x, self._split, axis=1)  # (L+1, 2)
        sxy = np.cumsum(part[:, ::-1], axis=1).T  # last W frames; all Wc frames
        iw = self._iw
        vx = sxx - sx * sx * iw
        vy = syy - sy * sy * iw
        r = sxy - sx * iw * sy
        r /= np.sqrt(np.maximum(vx * vy, self._floor))
        return r

    def _long_held(self, lo: int, hi: int, avail: int) -> float:
        """The best ``r(l)``, ``lo <= l <= hi``, over the long window (:attr:`Wl_` frames),
        from the history alone (``-inf`` where the lagged window reaches before the stream)."""
        h, n, W = self._hh[0], self.n_hist_, self.Wl_
        x = h[n - W:]
        xm = x - np.add.reduce(x) / W
        sxx = float(np.add.reduce(xm * xm))
        best = -math.inf
        for lag in range(lo, min(hi, avail - W) + 1):
            y = h[n - W - lag:n - lag]
            ym = y - np.add.reduce(y) / W
            den = math.sqrt(sxx * float(np.add.reduce(ym * ym)))
            if den > self._floor:
                best = max(best, float(np.add.reduce(xm * ym)) / den)
        return best

    def _young(self, R: np.ndarray, avail: int) -> None:
        """A young stream (its first ``Wc + 2 lag_max`` frames after the warm-up): no window
        may reach before it, where the history is zeros (speech that starts after a pause
        then correlates by chance).  In place: the comb row is ``-inf`` wherever its lagged
        window reaches before the stream; the salience row is ``r`` over the last
        ``min(W, avail - l)`` frames, ``-inf`` below ``young_window`` s."""
        R[1, self._reach[1] > avail] = -math.inf
        h, n = self._hh[0], self.n_hist_
        for lag in np.flatnonzero(self._reach[0] > avail).tolist():
            w = avail - lag
            if w < self.Wy_:
                R[0, lag] = -math.inf
                continue
            x = h[n - w:]
            y = h[n - w - lag:n - lag]
            xm = x - np.add.reduce(x) / w
            ym = y - np.add.reduce(y) / w
            den = math.sqrt(float(np.add.reduce(xm * xm)) * float(np.add.reduce(ym * ym)))
            R[0, lag] = float(np.add.reduce(xm * ym)) / den if den > self._floor else 0.0

    def _slow(self, r: np.ndarray, lag: int) -> bool:
        """Whether the period ``lag`` is explained by a pulse slower than ``min_bpm``: ``r`` at
        twice the lag, beyond the beat range, well above ``r`` at the lag (30-BPM clicks read
        at 60 BPM: every other beat is empty)."""
        return 2 * lag > self.lag_max_ and float(r[2 * lag]) >= float(r[lag]) + self.slow_margin

    def _hop(self, e: list[float], f: list[float]) -> tuple:
        k = len(e)
        w0 = self.warmup_frames_ - self._frames
        if w0 > 0:  # the onset of the stream itself is no beat: its first frames count as silence
            e = [0.0] * min(w0, k) + e[w0:]
        hh = self._hh
        hh[:, :-k] = hh[:, k:]
        hh[:, -k:] = (e, [v * v for v in e])
        fl = self._flux
        fl.extend(f)  # a deque of the last second's flux
        self._frames += k
        avail = self._frames - self.warmup_frames_  # frames of the stream inside the windows
        tol, lmin = self.lag_tolerance, self.lag_min_
        R = self._acf()
        if avail < self._reach[1, -1]:
            self._young(R, avail)
        rr = R[0, self._h0:self.lag_max_ + 1].tolist()
        n_fast = lmin - self._h0
        rl = rr[n_fast:]
        best = max(rl)
        arg = lmin + rl.index(best)
        comb_l = ((R[1, lmin:self.lag_max_ + 1] + R[1, 2 * lmin:2 * self.lag_max_ + 1:2])
                  * 0.5).tolist()
        comb = max(comb_l)
        comb_arg = lmin + comb_l.index(comb)
        active = avail >= self.Wy_ and sum(fl) >= self.min_flux * self.n_flux_
        # a pulse faster than the beat range explains the period (300-BPM clicks, a tone's
        # leakage pattern): r at a lag below the range as high as the salience
        fast = n_fast > 0 and max(rr[:n_fast]) >= self.fast_ratio * best
        ok = active and not fast
        # the pulse repeats at twice its period too (unless the stream is too young to tell):
        # one chance coincidence of two claps does not
        young = R[0, 2 * arg] == -math.inf
        need = self.open_salience if self._reach[0, arg] <= avail else self.young_salience
        cond_a = ok and best >= need and abs(arg - self._prev_lag) <= tol and \
            (young or float(R[0, 2 * arg]) >= self.repeat_salience) and not self._slow(R[0], arg)
        cond_b = ok and comb >= self.open_comb and not self._slow(R[1], comb_arg)
        self._prev_lag = arg
        self._count_a = self._count_a + 1 if cond_a else 0
        self._count_b = self._count_b + 1 if cond_b else 0
        if not self._open:
            if self._count_a >= self.open_hops or self._count_b >= self.open_hops:
                self._open, self._count_off = True, 0
                self._lag = arg if self._count_a >= self.open_hops else comb_arg
        else:
            lo = max(self._lag - tol, lmin)
            seg = rl[lo - lmin:min(self._lag + tol, self.lag_max_) - lmin + 1]
            held = max(seg)
            if cond_a:
                self._lag = arg
            elif cond_b:
                self._lag = comb_arg
            elif held >= self.hold_salience:
                self._lag = lo + seg.index(held)
            # once open, a pulse faster than the range (the eighth notes of a cha-cha) does
            # not close it while the held beat goes on: such clicks never opened it
            good = (ok and (cond_a or cond_b)) or (active and (
                held >= self.hold_salience or
                self._long_held(lo, min(self._lag + tol, self.lag_max_), avail)
                >= self.long_salience))
            self._count_off = 0 if good else self._count_off + 1
            if self._count_off >= self.close_hops:
                self._open, self._count_off = False, 0
        # the time by which the last frame's window has been heard
        t = ((self._frames - 1) * self.onset_.hop + self.onset_.win // 2) / self.onset_.sr
        bpm = 60.0 * self.fps_ / self._lag if self._open else math.nan
        if self.trace:
            self.trace_.append((t, self._open, best, need, 60.0 * self.fps_ / arg, active,
                                fast, cond_a, cond_b))
        return (t, self._open, best, bpm)
