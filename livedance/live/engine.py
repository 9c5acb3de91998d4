"""The live engine: audio blocks in, pose frames out, on the beat.

Per audio block (mono, at :data:`SR`):

1. a level gate (RMS per :attr:`LiveEngine.LEVEL_HOP` samples) cuts the stream into *sections*
   of music: a section ends once the level has stayed below ``silence_db`` for
   ``gap_seconds``, and the next starts at the first loud hop after it (a pause, the next
   track of a set);
2. :class:`~livedance.audio.beats.OnlineBeatTracker` — beats, bar positions, tempo;
3. :class:`~livedance.audio.features.MFCC` / :class:`~livedance.audio.features.CSCC` online —
   the style classifier's windows and the measure features (pooled to the model's rate and
   standardised causally, with the running mean and spread of everything heard so far);
4. the style of each section: from its first ``style_seconds`` (or given), then re-checked every
   ``recheck_seconds`` on the last ``style_seconds``; after ``switch_windows`` confident
   (``switch_confidence``) votes in a row for another style the dance changes at the end of the
   figures already decided (a DJ mixing from a cha-cha into a waltz);
5. one *dance* per section and style: an :class:`~livedance.learn.online.OnlineChoreographer`
   decides the next figure ``lead`` beats before it starts (the motion must bend into it),
   from the music heard up to then (``read_ahead`` seconds of it after the output clock when
   the source can be read ahead, e.g. a file; 0 for a room), and a
   :class:`~livedance.motion.stream.MotionStream` makes its beat-grid motion, continuing on the
   floor where the previous dance left off;
6. the output clock: frames at ``fps`` for the times ``read_ahead`` behind the analysis, each
   read at its position on the beat (the *dance clock*: the line through the section's last
   two beats, eased onto each new beat so it never jumps or runs backwards within a
   section), then :class:`~livedance.motion.stream.FootPlanter`.

Before a section's first figure the dancer stands; when the music stops it dances out the
figures already decided on the last tempo and steps into the rest pose over one beat; a new
dance blends in from the previous pose over its first beat.  Everything downstream of the audio
is decided from data only (the beats up to :attr:`~LiveEngine.DECIDE_MARGIN` before the time
of a decision, the level hops, the fixed style windows), so :meth:`LiveEngine.process` on a
whole signal and :meth:`LiveEngine.process_online` on any blocks give the same frames
(``tests/test_live_engine.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from livedance.audio.beats import OnlineBeatTracker
from livedance.audio.features import CSCC, MFCC

SR = 22050  #: the engine's sample rate (the models' features are computed at it)
_ROOT_XZ, _YAW = [0, 2], 3


def _index_lines(times: np.ndarray, win: np.ndarray, mask: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares lines of beat index against time, one per row of ``win (k, W)`` (beat
    indices into ``times``; only those where ``mask``): ``(intercept, slope in beats per s,
    ok)`` per row; a row without two distinct times gets slope 0 and ``ok`` False."""
    w = mask.astype(float)
    tb = times[np.clip(win, 0, len(times) - 1)] * w
    ib = win * w
    m, st, si = w.sum(1), tb.sum(1), ib.sum(1)
    var = m * (tb * tb).sum(1) - st * st
    ok = var > 1e-12
    slope = np.where(ok, (m * (tb * ib).sum(1) - st * si) / np.where(ok, var, 1.0), 0.0)
    return (si - slope * st) / np.maximum(m, 1.0), slope, ok


@dataclass
class LiveFrame:
    """One output pose: ``time`` (s, stream time), ``angles (n_dof,)``, the dance-clock
    ``beat`` (fractional index into :attr:`LiveEngine.beats`; ``nan`` while no music), the
    ``beat_in_bar`` (1-based, in the dance's ``meter``; 0 outside a dance), ``bpm``,
    ``figure`` (label or ``""`` while standing), ``style`` (``""`` until known), and the events
    since the previous frame: ``new_beat`` (a beat passed) and ``new_figure`` (a figure
    started)."""

    time: float
    angles: np.ndarray
    beat: float
    beat_in_bar: int
    bpm: float
    figure: str
    style: str
    new_beat: bool = False
    new_figure: bool = False
    meter: int = 4


@dataclass
class Section:
    """A stretch of music between silences: ``start`` (s, first loud hop), ``quiet_from`` and
    ``end`` (s: where the silence after it began and when it had lasted ``gap_seconds``;
    ``inf`` while the music goes on), ``style`` and its confidence once decided, ``checks``
    (style windows done) and ``votes`` (consecutive confident votes for ``candidate``)."""

    start: float
    quiet_from: float = math.inf
    end: float = math.inf
    style: str = ""
    confidence: float = 0.0
    checks: int = 0
    votes: int = 0
    candidate: str = ""


@dataclass
class Dance:
    """One style's dance within a section: from beat ``start_beat`` (a bar line of ``meter``,
    placed from the bar position the tracker gave at ``ref_beat``) to ``end_beat`` (the end of
    its last figure, or where the music stopped, once ended at stream time ``t_end``)."""

    style: str
    meter: int
    section: int
    start_beat: int
    ref_beat: int
    choreo: object
    motion: object
    end_beat: float | None = None
    t_end: float = math.inf
    pushes: list = field(default_factory=list)  # (stream time, beat readable from then on)
    seen: int = 0  # usable beats the figures have been decided with


@dataclass
class _Clock:
    beat: float = float("nan")  # dance-clock beat position of the last output frame
    section: int = -1  # the section whose beats it follows


@dataclass
class LiveState:
    """What the engine knows (for status lines and tests): the latest ``style`` and its
    confidence, the ``bpm``, every committed figure, and the style changes as
    ``(stream time s, style)``."""

    style: str = ""
    style_confidence: float = 0.0
    bpm: float = float("nan")
    figures: list = field(default_factory=list)
    switches: list = field(default_factory=list)


class LiveEngine:
    """Streaming music-to-dance engine.

    Parameters
    ----------
    model: a :class:`~livedance.learn.model.DanceModel` with motion models (H^d).
    fps: output frame rate (Hz).
    style: dance this style (else the classifier decides, per section).
    scenario, seed: the choreography scenario (:data:`~livedance.learn.decode.SCENARIOS`).
    read_ahead: seconds the analysis runs ahead of the output clock (0 for a live room).
    method, variation: the motion generator's (``"mlpg"``/``"thesis"``, random variation).
    style_seconds: length of the style windows (s).
    lead: beats before a figure's start at which it is decided (at least the motion's one-beat
        tail + one beat of margin; more at fast tempi, so that the decision margin and the
        generation time fit: 4 beats at 200 BPM).
    ease: seconds over which the dance clock catches up with a new beat.
    threaded: decide figures and generate their motion in a worker thread (a 16-beat figure's
        MLPG takes ~0.1 s: on stage it must not hold up the frames).  The output is the same:
        the worker starts as soon as the data allow and the frames only read motion that is
        final; if a frame needs motion the worker has not delivered, the engine waits for it.
    recheck_seconds: re-classify the style every this many seconds of a section (0: never).
    switch_confidence, switch_windows: a re-check votes for another style when its confidence
        is at least this; that many votes in a row change the dance.
    silence_db: hops quieter than this RMS level (dB re full scale) are silence.
    gap_seconds: silence that long ends a section (>= 1 s).
    rhythm_weight: weight of the classifier's tempo-and-meter term in the style windows (2:
        an 8-s window's MFCCs say less than a whole piece's; ``bench/live_styles.py``).
    settle_seconds: the tracker's beats of a section's first seconds (it is still locking on)
        do not enter the rhythm term.

    ``process_online(block)`` → new :class:`LiveFrame` s (output times up to the analysed time
    minus ``read_ahead``); ``finish()`` → the remaining frames; ``process(y)`` whole signal;
    ``reset()``.  ``sections`` and ``dances`` record what happened.
    """

    #: samples per level-gate hop (11.6 ms): a section's first hop is known before any beat in
    #: it is reported (the tracker reports a beat >= 23 ms after it), so a beat's section
    #: never depends on how the stream was cut into blocks
    LEVEL_HOP = 256
    BLEND_S = 0.5  #: seconds over which the pose moves into a new dance or the rest pose
    #: decisions at stream time ``T`` use the beats up to ``T - DECIDE_MARGIN``: by then every
    #: such beat is reported and the measure features up to it computed (0.26 s latency), so
    #: what is decided by ``T`` does not depend on how the stream was cut into blocks
    DECIDE_MARGIN = 0.5
    #: a beat is used by the clock of output time ``t`` once the analysis has passed its time
    #: by this much at ``t + read_ahead`` (the tracker reports a beat a few ms after it)
    BEAT_MARGIN = 0.25
    FIT_BEATS = 2  #: beats in the dance clock's line (the last beat interval; bench/live_tempo.py)
    GENERATE_S = 0.35  #: seconds allowed to decide a figure and generate its motion

    def __init__(self, model, fps: float = 60.0, style: str | None = None,
                 scenario: str = "best", seed: int = 0, read_ahead: float = 0.0,
                 method: str = "mlpg", variation: float = 0.5, style_seconds: float = 8.0,
                 lead: int = 3, ease: float = 0.4, threaded: bool = False,
                 recheck_seconds: float = 16.0, switch_confidence: float = 0.8,
                 switch_windows: int = 2, silence_db: float = -50.0, gap_seconds: float = 2.0,
                 rhythm_weight: float = 2.0, settle_seconds: float = 5.0):
        from livedance.motion.synthesize import MotionGenerator

        if model.dance is None:
            raise ValueError("the model has no motion models (H^d): train it with captures")
        if style is not None and style not in model.style.styles_:
            raise ValueError(f"style {style!r}: the model knows {', '.join(model.style.styles_)}")
        if read_ahead < 0:
            raise ValueError("read_ahead must be >= 0 s")
        if lead < 2:
            raise ValueError("lead must be >= 2 beats")
        if gap_seconds < 1.0:
            raise ValueError("gap_seconds must be >= 1 s")
        if recheck_seconds < 0 or switch_windows < 1:
            raise ValueError("recheck_seconds must be >= 0 and switch_windows >= 1")
        self.model, self.fps = model, float(fps)
        self.fixed_style, self.scenario, self.seed = style, scenario, seed
        self.read_ahead, self.style_seconds = float(read_ahead), float(style_seconds)
        self.lead, self.ease = int(lead), float(ease)
        self.threaded = bool(threaded)
        self.recheck_seconds = float(recheck_seconds)
        self.switch_confidence, self.switch_windows = float(switch_confidence), int(switch_windows)
        self.silence_db, self.gap_seconds = float(silence_db), float(gap_seconds)
        self.rhythm_weight, self.settle_seconds = float(rhythm_weight), float(settle_seconds)
        self._pool = None
        self.skeleton = model.skeleton()
        self.generator = MotionGenerator(self.skeleton, model.motions(), fps=fps, method=method,
                                         variation=variation, seed=seed)
        self.pool = int(model.config["pool"])
        self.reset()

    # ------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Start a new stream."""
        from livedance.motion.stream import FootPlanter

        self.tracker = OnlineBeatTracker(SR)
        self.mfcc_ext, self.cscc_ext = MFCC(SR), CSCC(SR)
        self.samples = 0
        self._beat_buf = np.zeros(256)  # beat times (s), grown by doubling; see `beats`
        self._n_beats = 0
        self._inter = np.zeros(0)  # dance-clock fit per beat (see _fits)
        self._slope = np.zeros(0)
        self._beat_sec = np.zeros(0, dtype=int)  # section of each fitted beat
        self._beat_floor = np.zeros(0, dtype=int)  # first beat of that section
        self.beat_in_bar: list[int] = []
        self.bpm: list[float] = []
        self.meters: list[int] = []
        self._mf: list[np.ndarray] = []  # MFCC chunks kept for the style windows
        self._mf0 = 0  # global frame index of the first kept chunk's first frame
        self._cscc_rest = np.zeros((0, 36))  # CSCC frames not yet pooled
        self._Xbuf = np.zeros((1024, 36))  # standardised measure features, grown by doubling
        self._n_X = 0
        self._sum = np.zeros(36)
        self._sq = np.zeros(36)
        self._n_raw = 0
        self._lv_rest = np.zeros(0, dtype=np.float32)  # samples of the unfinished level hop
        self._lv_hops = 0
        self._quiet = 0  # quiet hops in a row
        self._music = False
        self.sections: list[Section] = []
        self._sec = 0  # the section the decisions are at
        self.state = LiveState()
        self.dances: list[Dance] = []
        self._dance: Dance | None = None  # the dance figures are being decided for
        self._pending_from: tuple[float, float] | None = None  # (time, beat) a new dance waits
        self.planter = FootPlanter(self.skeleton, self.fps,
                                   floor_radius=2.0 * self.generator.floor_radius)
        self._clock = _Clock()
        self._n_out = 0  # output frames emitted
        self._figure = ""
        self._rest = self._rest_pose()
        # pose blending state (see _blend): the dance shown, since when, from which pose
        self._tr = {"id": -1, "t": -np.inf, "src": self._rest, "src_lift": 0.0,
                    "pose": self._rest, "lift": 0.0, "anchors": {}}
        self._job = None
        if self.threaded and self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(1, thread_name_prefix="livedance-choreo")

    def _rest_pose(self) -> np.ndarray:
        from livedance.motion.synthesize import FOOT_CLEARANCE

        a = np.zeros(self.skeleton.n_dof)
        a[1] = self.skeleton.hip_height() + FOOT_CLEARANCE
        return a

    def _rest_at(self, pose: np.ndarray | None) -> np.ndarray:
        """The rest pose where ``pose`` stands on the floor (its root xz and heading)."""
        r = self._rest.copy()
        if pose is not None:
            r[_ROOT_XZ] = pose[_ROOT_XZ]
            r[_YAW] = pose[_YAW]
        return r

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

    # the latest dance, for status lines and tests
    @property
    def style(self) -> str | None:
        """The style being danced (or decided for the current section), else ``None``."""
        if self._dance is not None:
            return self._dance.style
        if self.fixed_style is not None:
            return self.fixed_style
        if self._sec < len(self.sections) and self.sections[self._sec].style:
            return self.sections[self._sec].style
        return None

    @property
    def meter(self) -> int:
        """Beats per bar of the current (else the last) dance, or of the style."""
        if self.dances:
            return self.dances[-1].meter
        return int(self.model.meters.get(self.style, 4)) if self.style else 4

    @property
    def start_beat(self) -> int | None:
        """First beat of the latest dance."""
        return self.dances[-1].start_beat if self.dances else None

    @property
    def ref_beat(self) -> int | None:
        """The beat whose bar position placed the latest dance."""
        return self.dances[-1].ref_beat if self.dances else None

    # ------------------------------------------------------------------------------------
    def process_online(self, block: np.ndarray) -> list[LiveFrame]:
        """Feed a block of mono samples at :data:`SR`; return the frames now due."""
        block = np.ascontiguousarray(block, dtype=np.float32).ravel()
        self._levels(block)  # before the beats: a beat's section is known when it arrives
        self.samples += len(block)
        for ev in self.tracker.process_online(block):
            self._add_beat(ev.time)
            self.beat_in_bar.append(ev.beat_in_bar)
            self.bpm.append(ev.bpm)
            self.meters.append(ev.meter)
        if self.fixed_style is None:  # MFCCs serve only the style windows
            m = self.mfcc_ext.process_online(block)
            if len(m):
                self._mf.append(m)
        self._add_cscc(self.cscc_ext.process_online(block))
        return self._advance(final=False)

    def finish(self) -> list[LiveFrame]:
        """End of stream: decide and emit what is left (up to the last analysed time)."""
        self._add_cscc(self.cscc_ext.finish())
        return self._advance(final=True)

    def process(self, y: np.ndarray) -> list[LiveFrame]:
        """Whole-signal form: the same frames as any block-by-block feeding."""
        self.reset()
        return self.process_online(y) + self.finish()

    # ------------------------------------------------------------------------------------
    def _levels(self, block: np.ndarray) -> None:
        """The level gate: open a section at the first loud hop, end it after a gap."""
        H = self.LEVEL_HOP
        x = np.concatenate([self._lv_rest, block]) if len(self._lv_rest) else block
        k = len(x) // H
        self._lv_rest = x[k * H:].copy()
        if k == 0:
            return
        ms = np.mean(np.square(x[: k * H].reshape(k, H), dtype=np.float64), axis=1)
        quiet = 10.0 * np.log10(ms + 1e-12) < self.silence_db
        need = int(math.ceil(self.gap_seconds * SR / H))
        n0 = self._lv_hops
        self._lv_hops += k
        if self._music and not quiet.any():  # music goes on
            self._quiet = 0
            return
        if not self._music and quiet.all():  # silence goes on
            self._quiet += k
            return
        for i, q in enumerate(quiet.tolist()):  # only where the level crosses
            if not q:
                self._quiet = 0
                if not self._music:
                    self._music = True
                    self.sections.append(Section(start=(n0 + i) * H / SR))
                continue
            self._quiet += 1
            if self._music and self._quiet == need:
                self._music = False
                s = self.sections[-1]
                s.quiet_from, s.end = (n0 + i + 1 - need) * H / SR, (n0 + i + 1) * H / SR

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

    # ------------------------------------------------------------------------------------
    def _usable(self, t: float | None) -> int:
        """Number of beats a decision at stream time ``t`` may use (all for ``None``)."""
        if t is None:
            return self._n_beats
        return int(np.searchsorted(self.beats, t - self.DECIDE_MARGIN, side="right"))

    def _window_end(self, s: Section) -> float | None:
        """End (s) of section ``s``'s next style window, or ``None`` when it has no more."""
        if self.fixed_style is not None:
            return None
        k = s.checks
        if k > 0 and (self.recheck_seconds <= 0 or not s.style):
            return None
        w = s.start + self.style_seconds + k * self.recheck_seconds
        return None if w + 1.0 > s.end else w

    def _events(self, final: bool) -> None:
        """Style windows and section ends, in stream-time order, up to the analysed time."""
        T = self.time
        while self._sec < len(self.sections):
            s = self.sections[self._sec]
            w = self._window_end(s)
            t_check = None if w is None else w + 1.0  # beats up to w are reported by then
            if t_check is not None and t_check <= T:
                self._catch_up(t_check)
                self._style_window(s, w, t_check)
            elif s.end <= T:
                self._catch_up(s.end)
                self._end_dance(s.end, s)
                self._sec += 1
            else:
                break
        keep = self.time - self.style_seconds - 2.0  # MFCC frames a future window may need
        if self._sec < len(self.sections):
            w = self._window_end(self.sections[self._sec])
            if w is not None:
                keep = min(keep, w - self.style_seconds)
        drop = int(keep * self.mfcc_ext.fps) - self._mf0
        while not final and self._mf and len(self._mf[0]) <= drop:  # whole chunks only
            drop -= len(self._mf[0])
            self._mf0 += len(self._mf.pop(0))

    def _style_window(self, s: Section, w: float, t: float) -> None:
        """Classify ``[w - style_seconds, w]``; the first window sets the section's style,
        later ones vote for a change."""
        fr = self.mfcc_ext.fps  # MFCC frames per second (sr / hop: 99.77 at 22.05 kHz)
        a = int(round((w - self.style_seconds) * fr)) - self._mf0
        e = int(round(w * fr)) - self._mf0
        s.checks += 1
        M = np.concatenate(self._mf)[max(a, 0): e] if self._mf else np.zeros((0, 39))
        if len(M) < 0.9 * self.style_seconds * fr:
            return
        b = self.beats
        m = (b >= max(w - self.style_seconds, s.start + self.settle_seconds)) & (b <= w)
        bb, bib = b[m], np.asarray(self.beat_in_bar[: len(b)])[m]
        st, conf = self.model.classify(M, bb if len(bb) >= 4 else None,
                                       bib if len(bb) >= 4 else None, self.rhythm_weight)
        self.state.style, self.state.style_confidence = st, conf
        if not s.style:
            s.style, s.confidence = st, conf
            self.state.switches.append((w, st))
            self._pending_from = (w, 0.0)
            return
        if st != s.style and conf >= self.switch_confidence:
            s.votes = s.votes + 1 if st == s.candidate else 1
            s.candidate = st
        else:
            s.votes, s.candidate = 0, ""
        if s.votes >= self.switch_windows:
            s.style, s.confidence, s.votes, s.candidate = st, conf, 0, ""
            self.state.switches.append((w, st))
            self._end_dance(t)
            prev = self.dances[-1].end_beat if self.dances else 0.0
            self._pending_from = (w, prev or 0.0)

    def _catch_up(self, t: float | None) -> None:
        """Start a dance and commit figures as far as the data at stream time ``t`` allow."""
        self._maybe_start(t)
        d = self._dance
        if d is not None:
            self._wait()
            self._decide(d, self.X, self.beats[: self._usable(t)], self.time if t is None else t)

    def _end_dance(self, t: float, stopped: Section | None = None) -> None:
        """The current dance takes no more figures: it ends where its last figure ends, or,
        when the music has ``stopped``, at the first bar line after its last beat."""
        d = self._dance
        self._dance = None
        if d is None:
            return
        self._wait()
        ms = d.motion
        d.t_end = t
        if stopped is not None:  # dance to the bar line after the beat the music stopped on
            n = self._usable(t)
            j = int(np.searchsorted(self.beats[:n], stopped.quiet_from, side="right")) - 1
            inter, slope = self._fits()
            at = inter[j] + slope[j] * stopped.quiet_from if 0 <= j < len(slope) else j
            at = max(float(at), float(j))
            bars = max(1, int(math.ceil((at - d.start_beat) / d.meter - 1e-9)))
            stop_at = d.start_beat + d.meter * bars
            if len(d.choreo.segments_) or n > 0:  # the figures left, decided now
                self._decide(d, self.X, self.beats[:n], t, end=stop_at)
        end = ms.pushed_beat if ms.pushed_beat is not None else float(d.start_beat)
        if stopped is not None:
            end = min(end, stop_at)
        d.end_beat = float(end)
        self._finish(d, t)

    def _maybe_start(self, t: float | None) -> None:
        """Create the section's dance: it starts on the first bar line at least ``lead + 1``
        beats after the beat one bar past the style decision (so that the tracker's bar
        position has settled a little), and after the previous dance's end."""
        from livedance.learn.online import OnlineChoreographer
        from livedance.motion.stream import MotionStream

        if self._dance is not None or self._sec >= len(self.sections):
            return
        s = self.sections[self._sec]
        style = self.fixed_style or s.style
        if not style or (t is not None and t > s.end):
            return
        if not self.model.style_labels(style):
            return  # music-only style: stand
        t_ref, earliest = (s.start, 0.0) if self.fixed_style is not None else \
            (self._pending_from or (s.start, 0.0))
        if self.fixed_style is not None and self.dances and self.dances[-1].section == self._sec:
            return  # a fixed style dances once per section
        n = self._usable(t)
        b = self.beats[:n]
        j0 = int(np.searchsorted(b, s.start, side="left"))
        meter = int(self.model.meters.get(style, 4))
        i0 = max(j0 + 3, int(np.searchsorted(b, t_ref, side="right")) - 1) + meter
        if n <= i0:
            return
        pos = (self.beat_in_bar[i0] - 1) % meter if self.meters[i0] == meter else 0
        period = 60.0 / self.bpm[i0] if self.bpm and self.bpm[i0] > 0 else 0.5
        # decided early enough at fast tempi too: the decision margin, the motion's one-beat
        # tail and the time to generate a figure (~0.1 s) must fit before it starts
        lead = max(self.lead, int(math.ceil((self.DECIDE_MARGIN + self.GENERATE_S) / period)) + 1)
        start = max(i0 + lead + 1, int(math.ceil(earliest - 1e-9)))
        start += (-(pos + start - i0)) % meter  # onto a bar line
        la = int(np.floor(self.read_ahead / period)) - lead
        k = len(self.dances)
        choreo = OnlineChoreographer(self.model, style, max(la, -64), self.scenario,
                                     self.seed + k)
        choreo.reset(start)
        motion = MotionStream(self.generator)
        if self.dances:  # go on from where the last dance left the dancer on the floor
            motion.continue_from(self.dances[-1].motion)
        d = Dance(style, meter, self._sec, start, i0, choreo, motion)
        self.dances.append(d)
        self._dance = d
        self._pending_from = None

    def close(self) -> None:
        """Stop the worker thread (``threaded``)."""
        if self._pool is not None:
            self._wait()
            self._pool.shutdown(wait=True)
            self._pool = None

    def _decide(self, d: Dance, X: np.ndarray, beats: np.ndarray, t: float,
                end: int | None = None) -> None:
        """Commit the figures the data allow (at stream time ``t``) and generate their motion;
        with ``end`` the music has stopped: the figures left tile the beats up to it.  Each
        push is stamped with the time its decision became possible (its horizon beat +
        :attr:`DECIDE_MARGIN`, at most ``t``): frames read the motion as it was then."""
        la = d.choreo.lookahead
        d.seen = max(d.seen, len(beats))
        segs = d.choreo.step(X, beats, None, final=end is not None, end=end)
        for seg in segs:
            d.motion.push(seg.label, seg.start_beat, seg.n_beats)
            h = max(0, seg.start_beat + la)
            tau = min(float(beats[h]) + self.DECIDE_MARGIN, t) if h < len(beats) else t
            d.pushes = d.pushes + [(tau, d.motion.readable_beat)]
            self.state.figures.append(seg)

    def _finish(self, d: Dance, t: float) -> None:
        """No more figures for ``d`` from stream time ``t``: all its motion is readable."""
        d.motion.finish()
        if d.pushes:
            d.pushes = d.pushes + [(max(t, d.pushes[-1][0]), d.motion.readable_beat)]

    def _wait(self) -> None:
        if self._job is not None:
            job, self._job = self._job, None
            job.result()  # re-raises a worker error here

    def _advance(self, final: bool) -> list[LiveFrame]:
        self._events(final)
        t_dec = None if final else self.time
        self._maybe_start(t_dec)
        d = self._dance
        if d is not None:
            beats = self.beats[: self._usable(t_dec)]
            if not final and len(beats) <= d.seen:
                pass  # no new beat: nothing new can be decided
            elif self.threaded and not final:
                if self._job is None or self._job.done():
                    self._wait()
                    self._job = self._pool.submit(self._decide, d, self.X, beats, self.time)
            else:
                self._wait()
                self._decide(d, self.X, beats, self.time)
            if final:
                self._finish(d, self.time)
        t_out = self.time - (0.0 if final else self.read_ahead)
        n_due = int(np.floor(t_out * self.fps + 1e-9)) + (1 if final else 0)
        if n_due <= self._n_out:
            return []
        t = np.arange(self._n_out, n_due) / self.fps
        self._n_out = n_due
        return self._frames(t)

    # ------------------------------------------------------------------------------------
    def _fits(self) -> tuple[np.ndarray, np.ndarray]:
        """Per beat ``j``: intercept and slope (beats per s) of the least-squares line through
        the beats ``max(first of its section, j-W+1)..j`` (index against time), computed once
        per new beat."""
        n, have = self._n_beats, len(self._slope)
        if n > have:
            W = self.FIT_BEATS
            jj = np.arange(have, n)
            starts = np.array([s.start for s in self.sections])
            sec = np.maximum(np.searchsorted(starts, self._beat_buf[have:n], side="right") - 1,
                             0) if len(starts) else np.zeros(n - have, dtype=int)
            first = np.searchsorted(self.beats, starts, side="left") if len(starts) else \
                np.zeros(1, dtype=int)
            floor = first[sec] if len(starts) else np.zeros(n - have, dtype=int)
            win = jj[:, None] + np.arange(1 - W, 1)[None, :]  # (k, W) beat indices
            inter, slope, _ = _index_lines(self._beat_buf, win, win >= floor[:, None])
            self._inter = np.concatenate([self._inter, inter])
            self._slope = np.concatenate([self._slope, slope])
            self._beat_sec = np.concatenate([self._beat_sec, sec])
            self._beat_floor = np.concatenate([self._beat_floor, floor])
        return self._inter, self._slope

    def _target_beat(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Beat position of output times ``t``, the tempo (BPM) and the section followed, from
        the beats usable at each (those of ``t``'s own section): between two of them (the
        analysis reads ahead) the least-squares line through the two beats either side of
        ``t`` (averaging the tracker's ±20 ms jitter; a beat it missed bends only the beats
        around it); past the last one the line through the last :attr:`FIT_BEATS` (2: the last
        beat interval), extrapolated — a longer fit lags behind tempo changes
        (``bench/live_tempo.py``); ``nan`` before two beats of a section."""
        b = self.beats
        n = len(b)
        nan = np.full(len(t), np.nan)
        if n < 2:
            return nan, nan, np.full(len(t), -1)
        k = np.searchsorted(b, t + self.read_ahead - self.BEAT_MARGIN, side="right")
        if len(self.sections) > 1:  # not the next section's beats (read ahead past its start)
            starts = np.array([s.start for s in self.sections])
            nxt = np.searchsorted(starts, t, side="right")
            first = np.append(np.searchsorted(b, starts, side="left"), n)
            k = np.minimum(k, first[np.minimum(nxt, len(starts))])
        j = np.clip(k - 1, 0, n - 1)
        inter, slope = self._fits()
        floor = self._beat_floor[j]
        pos, rate = inter[j] + slope[j] * t, slope[j]
        # inside the heard beats: the local line through beats i-1 .. i+2 (i: at or before t)
        i = np.searchsorted(b, t, side="right") - 1
        inside = (i >= floor) & (i + 1 <= k - 1)
        if inside.any():
            win = i[inside, None] + np.arange(-1, 3)[None, :]
            li, ls, good = _index_lines(b, win, (win >= floor[inside, None])
                                        & (win <= (k[inside] - 1)[:, None]))
            ii = np.flatnonzero(inside)[good]
            rate = rate.copy()
            pos[ii] = li[good] + ls[good] * t[ii]
            rate[ii] = ls[good]
        ok = (k >= 1) & (j - floor >= 1) & (rate > 0)
        sec = np.where(k >= 1, self._beat_sec[j], -1)
        return np.where(ok, pos, np.nan), np.where(ok, 60.0 * rate, np.nan), sec

    def _frames(self, t: np.ndarray) -> list[LiveFrame]:
        target, tempo, sec = self._target_beat(t)
        dt = 1.0 / self.fps
        g = 1.0 - np.exp(-dt / self.ease)
        clock = np.empty(len(t))
        cb, csec = self._clock.beat, self._clock.section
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
        prev_beat = self._clock.beat
        self._clock.beat, self._clock.section = cb, csec
        n = len(t)
        dpose = np.zeros((n, self.skeleton.n_dof))  # the dances' poses
        dlift = np.zeros(n)
        did = np.full(n, -1)  # which dance each frame shows (-1: none)
        labels = np.full(n, "", dtype=object)
        style = np.full(n, "", dtype=object)
        meter = np.full(n, self.meter)
        bib = np.zeros(n, dtype=int)
        d = self._dance
        if self._job is not None and d is not None and np.isfinite(clock).any() \
                and np.nanmax(clock) > d.motion.readable_beat \
                and np.nanmax(clock) >= d.start_beat:
            # a frame needs motion the worker has not delivered: wait, and decide what the
            # data allow now (what the synchronous engine has done by this block)
            self._wait()
            self._decide(d, self.X, self.beats[: self._usable(self.time)], self.time)
        fin = np.isfinite(clock)
        ta = t + self.read_ahead  # the analysis time each frame may use
        for k, dn in enumerate(self.dances):
            on = fin & (sec == dn.section) & (clock >= dn.start_beat)
            nxt = self.dances[k + 1] if k + 1 < len(self.dances) else None
            holds = nxt is not None and nxt.section == dn.section  # a dance follows: hold
            if holds:
                on &= clock < nxt.start_beat
            if not on.any() or not dn.pushes:
                continue
            taus = np.array([p[0] for p in dn.pushes])
            tops = np.array([p[1] for p in dn.pushes])
            idx = np.searchsorted(taus, ta[on], side="right") - 1
            rows = np.flatnonzero(on)[idx >= 0]
            if not len(rows):
                continue
            c, top = clock[rows], tops[idx[idx >= 0]]  # top: readable at that time
            end = np.inf if dn.end_beat is None else dn.end_beat
            past = (dn.t_end <= ta[rows]) & (c >= np.minimum(top, end))  # after its figures
            a, li, lab = dn.motion.frames(np.minimum(c, top))
            keep = ~past | holds
            r = rows[keep]
            dpose[r], dlift[r], did[r] = a[keep], li[keep], k
            labels[r] = np.where(past[keep], "", lab[keep])
            style[r], meter[r] = dn.style, dn.meter
            bib[r] = (np.floor(c[keep]).astype(int) - dn.start_beat) % dn.meter + 1
        standing = np.zeros(n, dtype=bool)
        for i, s in enumerate(self.sections):  # after the music: no beats while standing
            if math.isfinite(s.end):
                standing |= fin & (sec == i) & (ta >= s.end) & (did < 0)
        for i in np.flatnonzero(fin & ~standing & (style == "")):
            if 0 <= sec[i] < len(self.sections):
                style[i] = self.fixed_style or self.sections[sec[i]].style
        angles, lift = self._blend(t, did, dpose, dlift)
        angles = self.planter.step(angles, lift)
        clock = np.where(standing, np.nan, clock)
        tempo = np.where(standing, np.nan, tempo)
        bib = np.where(standing, 0, bib)
        out = []
        last_int = np.floor(prev_beat) if np.isfinite(prev_beat) else np.nan
        for i in range(n):
            c = clock[i]
            new_beat = bool(np.isfinite(c) and (not np.isfinite(last_int)
                                                or np.floor(c) != last_int))
            last_int = np.floor(c) if np.isfinite(c) else np.nan
            fig = str(labels[i])
            out.append(LiveFrame(float(t[i]), angles[i], float(c), int(bib[i]), float(tempo[i]),
                                 fig, str(style[i]), new_beat, bool(fig) and fig != self._figure,
                                 int(meter[i])))
            self._figure = fig
        return out

    def _blend(self, t: np.ndarray, did: np.ndarray, dpose: np.ndarray, dlift: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Output poses: the dance's pose, or the rest pose where the dancer stands, moved into
        over :attr:`BLEND_S` from the pose shown when the dance (or none) changed.  Each dance
        is anchored on the floor where the dancer was when it first showed (its root moved and
        turned so that it starts there, facing the same way): no slide into a new dance."""
        b = self._tr
        n = len(t)
        if n and np.all(did == b["id"]) and t[0] - b["t"] >= self.BLEND_S:  # no change
            if did[0] < 0:
                out = np.repeat(self._rest_at(b["src"])[None], n, axis=0), dlift * 0
            else:
                out = self._anchored(int(did[0]), dpose), dlift
            b["pose"], b["lift"] = out[0][-1], float(out[1][-1])
            return out
        angles, lift = np.empty_like(dpose), np.empty(n)
        for i in range(n):  # only around a change
            k = int(did[i])
            if k != b["id"]:
                b.update(id=k, t=float(t[i]), src=b["pose"], src_lift=b["lift"])
                if k >= 0 and k not in b["anchors"]:
                    src, p = b["src"], dpose[i]
                    b["anchors"][k] = (src[_YAW] - p[_YAW], p[_ROOT_XZ].copy(),
                                       src[_ROOT_XZ].copy())
            if k >= 0:
                tgt, tl = self._anchored(k, dpose[i: i + 1])[0], dlift[i]
            else:
                tgt, tl = self._rest_at(b["src"]), 0.0
            w = min(1.0, (t[i] - b["t"]) / self.BLEND_S)
            angles[i] = b["src"] + w * (tgt - b["src"]) if w < 1.0 else tgt
            lift[i] = b["src_lift"] + w * (tl - b["src_lift"])
            b["pose"], b["lift"] = angles[i], float(lift[i])
        return angles, lift

    def _anchored(self, k: int, pose: np.ndarray) -> np.ndarray:
        """Dance ``k``'s poses ``(n, n_dof)`` moved by its floor anchor."""
        from livedance.motion.synthesize import rot_y

        dyaw, p0, q0 = self._tr["anchors"][k]
        out = pose.copy()
        out[:, _ROOT_XZ] = q0 + rot_y(dyaw, pose[:, _ROOT_XZ] - p0)
        out[:, _YAW] += dyaw
        return out
