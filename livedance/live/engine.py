"""The live engine: audio blocks in, pose frames out, on the beat.

Per audio block (mono, at :data:`SR`):

1. :class:`~livedance.audio.beats.OnlineBeatTracker` — beats, bar positions, tempo;
2. :class:`~livedance.audio.features.MFCC` / :class:`~livedance.audio.features.CSCC` online —
   the style classifier's window and the measure features (pooled to the model's rate and
   standardised causally, with the running mean and spread of everything heard so far);
3. the style, once: from the first ``style_seconds`` of music (or given);
4. :class:`~livedance.learn.online.OnlineChoreographer` — the next figure is decided
   ``lead`` beats before it starts (the motion must bend into it), from the music heard up to
   then (``read_ahead`` seconds of it after the output clock when the source can be read ahead,
   e.g. a file; 0 for a room);
5. :class:`~livedance.motion.stream.MotionStream` — the figure's beat-grid motion;
6. the output clock: frames at ``fps`` for the times ``read_ahead`` behind the analysis, each
   read at its position on the beat (the *dance clock*: the tracked beats, extrapolated at the
   current tempo and eased onto each new beat so it never jumps or runs backwards), then
   :class:`~livedance.motion.stream.FootPlanter`.

Before the first figure the dancer stands in the rest pose.  Everything downstream of the audio
is decided from data only (the beat at which the style was decided, the beats heard up to a
decision's horizon), so :meth:`LiveEngine.process` on a whole signal and
:meth:`LiveEngine.process_online` on any blocks give the same frames
(``tests/test_live_engine.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from livedance.audio.beats import OnlineBeatTracker
from livedance.audio.features import CSCC, MFCC

SR = 22050  #: the engine's sample rate (the models' features are computed at it)


@dataclass
class LiveFrame:
    """One output pose: ``time`` (s, stream time), ``angles (n_dof,)``, the dance-clock
    ``beat`` (fractional index into :attr:`LiveEngine.beats`), ``beat_in_bar`` (1-based, of
    the beat in the dance's meter; 0 before the dance), ``bpm``, ``figure`` (label or
    ``""`` while standing), ``style`` (``""`` until known), and the events since the previous
    frame: ``new_beat`` (a beat passed) and ``new_figure`` (a figure started)."""

    time: float
    angles: np.ndarray
    beat: float
    beat_in_bar: int
    bpm: float
    figure: str
    style: str
    new_beat: bool = False
    new_figure: bool = False


@dataclass
class _Clock:
    beat: float = float("nan")  # dance-clock beat position of the last output frame
    time: float = float("nan")


@dataclass
class LiveState:
    """What the engine knows (for status lines and tests)."""

    style: str = ""
    style_confidence: float = 0.0
    bpm: float = float("nan")
    figures: list = field(default_factory=list)


class LiveEngine:
    """Streaming music-to-dance engine.

    Parameters
    ----------
    model: a :class:`~livedance.learn.model.DanceModel` with motion models (H^d).
    fps: output frame rate (Hz).
    style: dance this style (else the classifier decides from the first ``style_seconds``).
    scenario, seed: the choreography scenario (:data:`~livedance.learn.decode.SCENARIOS`).
    read_ahead: seconds the analysis runs ahead of the output clock (0 for a live room).
    method, variation: the motion generator's (``"mlpg"``/``"thesis"``, random variation).
    lead: beats before a figure's start at which it is decided (at least the motion's one-beat
        tail + one beat of margin).
    ease: seconds over which the dance clock catches up with a new beat.
    threaded: decide figures and generate their motion in a worker thread (a 16-beat figure's
        MLPG takes ~0.1 s: on stage it must not hold up the frames).  The output is the same:
        the worker starts as soon as the data allow and the frames only read motion that is
        final; if a frame needs motion the worker has not delivered, the engine waits for it.

    ``process_online(block)`` → new :class:`LiveFrame` s (output times up to the analysed time
    minus ``read_ahead``); ``finish()`` → the remaining frames; ``process(y)`` whole signal;
    ``reset()``.
    """

    def __init__(self, model, fps: float = 60.0, style: str | None = None,
                 scenario: str = "best", seed: int = 0, read_ahead: float = 0.0,
                 method: str = "mlpg", variation: float = 0.5, style_seconds: float = 8.0,
                 lead: int = 3, ease: float = 0.25, threaded: bool = False):
        from livedance.motion.synthesize import MotionGenerator

        if model.dance is None:
            raise ValueError("the model has no motion models (H^d): train it with captures")
        if style is not None and style not in model.style.styles_:
            raise ValueError(f"style {style!r}: the model knows {', '.join(model.style.styles_)}")
        if read_ahead < 0:
            raise ValueError("read_ahead must be >= 0 s")
        if lead < 2:
            raise ValueError("lead must be >= 2 beats")
        self.model, self.fps = model, float(fps)
        self.fixed_style, self.scenario, self.seed = style, scenario, seed
        self.read_ahead, self.style_seconds = float(read_ahead), float(style_seconds)
        self.lead, self.ease = int(lead), float(ease)
        self.threaded = bool(threaded)
        self._pool = None
        self.skeleton = model.skeleton()
        self.generator = MotionGenerator(self.skeleton, model.motions(), fps=fps, method=method,
                                         variation=variation, seed=seed)
        self.pool = int(model.config["pool"])
        self.reset()

    # ------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Start a new stream."""
        from livedance.motion.stream import FootPlanter, MotionStream

        self.tracker = OnlineBeatTracker(SR)
        self.mfcc_ext, self.cscc_ext = MFCC(SR), CSCC(SR)
        self.samples = 0
        self._beat_buf = np.zeros(256)  # beat times (s), grown by doubling; see `beats`
        self._n_beats = 0
        self._inter = np.zeros(0)  # dance-clock fit per beat (see _fits)
        self._slope = np.zeros(0)
        self.beat_in_bar: list[int] = []
        self.bpm: list[float] = []
        self.meters: list[int] = []
        self._mfcc: list[np.ndarray] = []  # MFCC frames, kept until the style is known
        self._n_mfcc = 0
        self._cscc_rest = np.zeros((0, 36))  # CSCC frames not yet pooled
        self._Xbuf = np.zeros((1024, 36))  # standardised measure features, grown by doubling
        self._n_X = 0
        self._sum = np.zeros(36)
        self._sq = np.zeros(36)
        self._n_raw = 0
        self.state = LiveState()
        self.style: str | None = None
        self.meter = 4
        self.choreo = None
        self.start_beat: int | None = None
        self.ref_beat: int | None = None  # the beat whose bar position placed the dance
        self.motion = MotionStream(self.generator)
        self.planter = FootPlanter(self.skeleton, self.fps,
                                   floor_radius=2.0 * self.generator.floor_radius)
        self._clock = _Clock()
        self._n_out = 0  # output frames emitted
        self._figure = ""
        self._rest = self._rest_pose()
        self._job = None
        if self.threaded and self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(1, thread_name_prefix="livedance-choreo")
        if self.fixed_style is not None:
            self._set_style(self.fixed_style, 1.0)

    def _rest_pose(self) -> np.ndarray:
        from livedance.motion.synthesize import FOOT_CLEARANCE

        a = np.zeros(self.skeleton.n_dof)
        a[1] = self.skeleton.hip_height() + FOOT_CLEARANCE
        return a

    @property
    def time(self) -> float:
        """Stream time analysed so far (s)."""
        return self.samples / SR

    @property
    def beats(self) -> np.ndarray:
        """Beat times tracked so far ``(n,)`` s (a view; never revised)."""
        return self._beat_buf[: self._n_beats]

    def _add_beat(self, t: float) -> None:
        if self._n_beats == len(self._beat_buf):
            grown = np.zeros(2 * len(self._beat_buf))
            grown[: self._n_beats] = self._beat_buf
            self._beat_buf = grown
        self._beat_buf[self._n_beats] = t
        self._n_beats += 1

    @property
    def X(self) -> np.ndarray:
        """Measure features heard so far ``(n, 36)`` at the model rate (a view)."""
        return self._Xbuf[: self._n_X]

    # ------------------------------------------------------------------------------------
    def process_online(self, block: np.ndarray) -> list[LiveFrame]:
        """Feed a block of mono samples at :data:`SR`; return the frames now due."""
        block = np.ascontiguousarray(block, dtype=np.float32).ravel()
        self.samples += len(block)
        for ev in self.tracker.process_online(block):
            self._add_beat(ev.time)
            self.beat_in_bar.append(ev.beat_in_bar)
            self.bpm.append(ev.bpm)
            self.meters.append(ev.meter)
        if self.style is None:  # MFCCs serve only the style decision
            m = self.mfcc_ext.process_online(block)
            if len(m):
                self._mfcc.append(m)
                self._n_mfcc += len(m)
        self._add_cscc(self.cscc_ext.process_online(block))
        return self._advance(final=False)

    def finish(self) -> list[LiveFrame]:
        """End of stream: decide and emit what is left (up to the last analysed time)."""
        self._add_cscc(self.cscc_ext.flush())
        return self._advance(final=True)

    def process(self, y: np.ndarray) -> list[LiveFrame]:
        """Whole-signal form: the same frames as any block-by-block feeding."""
        self.reset()
        return self.process_online(y) + self.finish()

    # ------------------------------------------------------------------------------------
    def _add_cscc(self, frames: np.ndarray) -> None:
        """Pool CSCC frames to the model rate and standardise them causally."""
        if len(frames) == 0:
            return
        buf = np.concatenate([self._cscc_rest, frames.astype(np.float64)])
        k = len(buf) // self.pool
        self._cscc_rest = buf[k * self.pool:]
        if k == 0:
            return
        P = buf[: k * self.pool].reshape(k, self.pool, -1).mean(axis=1)
        cs = self._sum + np.cumsum(P, axis=0)
        cq = self._sq + np.cumsum(P * P, axis=0)
        n = self._n_raw + np.arange(1, k + 1)[:, None]
        mu = cs / n
        sd = np.sqrt(np.maximum(cq / n - mu * mu, 0.0))
        self._sum, self._sq, self._n_raw = cs[-1], cq[-1], self._n_raw + k
        Z = (P - mu) / np.where(sd > 1e-6, sd, 1.0)
        if self._n_X + k > len(self._Xbuf):
            grown = np.zeros((max(2 * len(self._Xbuf), self._n_X + k), 36))
            grown[: self._n_X] = self._Xbuf[: self._n_X]
            self._Xbuf = grown
        self._Xbuf[self._n_X: self._n_X + k] = Z
        self._n_X += k

    def _set_style(self, style: str, conf: float) -> None:
        self.style = style
        self.state.style, self.state.style_confidence = style, conf
        self.meter = int(self.model.meters.get(style, 4))

    def _maybe_style(self) -> None:
        """Decide the style from exactly the first ``style_seconds`` of MFCCs (and the beats
        in them), once that much has been heard."""
        need = int(round(self.style_seconds * 100))
        if self.style is not None or self._n_mfcc < need:
            return
        M = np.concatenate(self._mfcc)[:need]
        t = need / 100.0
        b = self.beats[self.beats <= t]
        if self.time < t + 1.0:  # beats up to t are only certain a little after t
            return
        bib = np.array(self.beat_in_bar[: len(b)])
        st, conf = self.model.classify(M, b if len(b) >= 4 else None,
                                       bib if len(b) >= 4 else None)
        self._set_style(st, conf)
        self._mfcc = []

    def _maybe_start(self) -> None:
        """Create the choreographer: the dance starts on the first bar line at least
        ``lead + 1`` beats after the beat at which the style was known."""
        from livedance.learn.online import OnlineChoreographer

        if self.choreo is not None or self.style is None or len(self.beats) < 4:
            return
        if not self.model.style_labels(self.style):
            return  # music-only style: stand
        # the reference beat: one bar after the last beat heard when the style became known
        # (or after the 4th beat), so that the tracker's bar position has settled a little
        t_style = 0.0 if self.fixed_style is not None else self.style_seconds
        i0 = max(3, int(np.searchsorted(self.beats, t_style, side="right")) - 1)
        i0 += self.meter
        if len(self.beats) <= i0:
            return
        # the tracker's bar position of that beat where it counts in the style's meter
        pos = (self.beat_in_bar[i0] - 1) % self.meter if self.meters[i0] == self.meter else 0
        self.ref_beat = i0
        start = i0 + self.lead + 1
        start += (-(pos + self.lead + 1)) % self.meter  # onto a bar line
        self.start_beat = start
        period = 60.0 / self.bpm[i0] if self.bpm else 0.5
        la = int(np.floor(self.read_ahead / period)) - self.lead
        self.choreo = OnlineChoreographer(self.model, self.style, max(la, -64), self.scenario,
                                          self.seed)
        self.choreo.reset(start)

    def close(self) -> None:
        """Stop the worker thread (``threaded``)."""
        if self._pool is not None:
            self._wait()
            self._pool.shutdown(wait=True)
            self._pool = None

    def _decide(self, X: np.ndarray, beats: np.ndarray) -> None:
        """Commit the figures the data allow and generate their motion."""
        for seg in self.choreo.step(X, beats, None, final=False):
            self.motion.push(seg.label, seg.start_beat, seg.n_beats)
            self.state.figures.append(seg)

    def _wait(self) -> None:
        if self._job is not None:
            job, self._job = self._job, None
            job.result()  # re-raises a worker error here

    def _advance(self, final: bool) -> list[LiveFrame]:
        self._maybe_style()
        self._maybe_start()
        if self.choreo is not None:
            if self.threaded and not final:
                if self._job is None or self._job.done():
                    self._wait()
                    self._job = self._pool.submit(self._decide, self.X, self.beats)
            else:
                self._wait()
                self._decide(self.X, self.beats)
            if final:
                self.motion.finish()
        t_out = self.time - (0.0 if final else self.read_ahead)
        n_due = int(np.floor(t_out * self.fps + 1e-9)) + (1 if final else 0)
        if n_due <= self._n_out:
            return []
        t = np.arange(self._n_out, n_due) / self.fps
        self._n_out = n_due
        return self._frames(t)

    # ------------------------------------------------------------------------------------
    #: a beat is used by the clock of output time ``t`` once the analysis has passed its time
    #: by this much at ``t + read_ahead`` (the tracker reports a beat a few ms after it), so
    #: the clock depends on the data only, not on how the stream was cut into blocks
    BEAT_MARGIN = 0.25
    FIT_BEATS = 8  #: beats in the dance clock's tempo and phase fit

    def _fits(self) -> tuple[np.ndarray, np.ndarray]:
        """Per beat ``j``: intercept and slope (beats per s) of the least-squares line through
        beats ``max(0, j-W+1)..j`` (index against time), computed once per new beat."""
        n, have = self._n_beats, len(self._slope)
        if n > have:
            W = self.FIT_BEATS
            jj = np.arange(have, n)
            win = jj[:, None] + np.arange(1 - W, 1)[None, :]  # (k, W) beat indices
            w = (win >= 0).astype(float)
            tb = self._beat_buf[np.maximum(win, 0)] * w
            ib = win * w
            m, st, si = w.sum(1), tb.sum(1), ib.sum(1)
            stt, sti = (tb * tb).sum(1), (tb * ib).sum(1)
            var = m * stt - st * st
            slope = np.where(var > 1e-12, (m * sti - st * si) / np.where(var > 1e-12, var, 1.0),
                             0.0)
            self._inter = np.concatenate([self._inter, (si - slope * st) / m])
            self._slope = np.concatenate([self._slope, slope])
        return self._inter, self._slope

    def _target_beat(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Beat position of output times ``t`` and the tempo (BPM), from the beats usable at
        each: the least-squares line (beat index against time) through the last
        :attr:`FIT_BEATS` of them, which averages out the tracker's ±20 ms jitter; ``nan``
        before two beats."""
        b = self.beats
        n = len(b)
        if n < 2:
            return np.full(len(t), np.nan), np.full(len(t), np.nan)
        k = np.searchsorted(b, t + self.read_ahead - self.BEAT_MARGIN, side="right")
        j = np.clip(k - 1, 1, n - 1)
        inter, slope = self._fits()
        pos = inter[j] + slope[j] * t
        ok = (k >= 2) & (slope[j] > 0)
        return np.where(ok, pos, np.nan), np.where(ok, 60.0 * slope[j], np.nan)

    def _frames(self, t: np.ndarray) -> list[LiveFrame]:
        target, tempo = self._target_beat(t)
        dt = 1.0 / self.fps
        g = 1.0 - np.exp(-dt / self.ease)
        clock = np.empty(len(t))
        cb = self._clock.beat
        rates = (dt * tempo / 60.0).tolist()
        for i, tb in enumerate(target.tolist()):  # a few flops per output frame (60/s)
            if not np.isfinite(tb):
                clock[i] = np.nan
                continue
            if not np.isfinite(cb):
                cb = tb
            else:
                pred = cb + rates[i]
                cb = max(cb, pred + g * (tb - pred))
            clock[i] = cb
        prev_beat = self._clock.beat
        self._clock.beat = cb
        n = len(t)
        angles = np.repeat(self._rest[None], n, axis=0)
        lift = np.zeros(n)
        labels = np.full(n, "", dtype=object)
        ms = self.motion
        if self._job is not None and self.choreo is not None and np.isfinite(clock).any() \
                and np.nanmax(clock) > ms.readable_beat and np.nanmax(clock) >= self.start_beat:
            # a frame needs motion the worker has not delivered: wait, and decide what the
            # data allow now (what the synchronous engine has done by this block)
            self._wait()
            self._decide(self.X, self.beats)
        if len(ms.euler_):
            on = np.isfinite(clock) & (clock >= ms.start_beat_)
            if on.any():
                a, li, lab = ms.frames(np.minimum(clock[on], ms.readable_beat))
                angles[on], lift[on], labels[on] = a, li, lab
        angles = self.planter.step(angles, lift)
        out = []
        style = self.style or ""
        last_int = np.floor(prev_beat) if np.isfinite(prev_beat) else np.nan
        for i in range(n):
            c = clock[i]
            new_beat = bool(np.isfinite(c) and (not np.isfinite(last_int)
                                                or np.floor(c) > last_int))
            if np.isfinite(c):
                last_int = np.floor(c)
            fig = str(labels[i])
            bib = 0
            if self.start_beat is not None and np.isfinite(c) and c >= self.start_beat:
                bib = int(np.floor(c) - self.start_beat) % self.meter + 1
            out.append(LiveFrame(float(t[i]), angles[i], float(c), bib, float(tempo[i]), fig,
                                 style,
                                 new_beat, bool(fig) and fig != self._figure))
            self._figure = fig
        return out
