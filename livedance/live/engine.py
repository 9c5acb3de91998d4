"""The live engine: audio blocks in, :class:`~livedance.frames.Frame` s out, on the beat.

Per audio block (mono, at :data:`SR`), each job in its own part:

1. the level gate (:class:`~livedance.live.sections.LevelGate`) cuts the stream into sections
   of music between silences (a pause, the next track of a set);
2. :class:`~livedance.audio.beats.OnlineBeatTracker` — beats, bar positions, tempo, kept in a
   :class:`~livedance.live.beatlog.BeatLog`;
3. :class:`~livedance.audio.features.MFCC` / :class:`~livedance.audio.features.CSCC` online —
   the style windows (:class:`~livedance.live.style_watch.StyleWatch`) and the measure features
   (:class:`~livedance.live.measure.CausalStandardiser`);
4. the style of each section: from its first ``style_seconds`` (or given), re-checked every
   ``recheck_seconds``; confident votes for another style change the dance;
5. one dance per section and style (:class:`~livedance.live.dances.Dances`): each figure
   decided ``lead`` beats before it starts, from the music heard up to then (``read_ahead``
   seconds of it after the output clock when the source can be read ahead, e.g. a file; 0
   for a room), its motion made on the beat grid at once;
6. the output: frames at ``fps`` for the times ``read_ahead`` behind the audio, each read
   at its position on the beat (:class:`~livedance.live.clock.DanceClock`), blended between
   dances and the rest pose (:class:`~livedance.live.pose.PoseBlender`), feet planted
   (:class:`~livedance.motion.stream.FootPlanter`), and built with their beat and figure
   events (:class:`~livedance.frames.FrameBuilder`).

While the music goes on (the music gate open in a section, no level change held:
:attr:`~livedance.live.sections.LevelGate.steady`), the beats, the music gate's decisions and
the features (2., 3.) are computed on at least :attr:`LiveEngine.ANALYSIS_BLOCK` samples at
once; the decisions and the frames still follow every block, at the time received
(:attr:`LiveEngine.now`), since what they use is analysed by then.  Where the gate may open
or a section start or end, every block is analysed as it comes.

Before a section's first figure the dancer stands; when the music stops it dances out the
figures already decided on the last tempo and steps into the rest pose; a new dance blends in
from the previous pose.  Everything downstream of the audio is decided from data only (the
beats up to :attr:`~LiveEngine.DECIDE_MARGIN` before the time of a decision, the level hops,
the fixed style windows), so :meth:`LiveEngine.process` on a whole signal and
:meth:`LiveEngine.process_online` on any blocks give the same frames
(``tests/test_live_engine.py``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from livedance.audio.beats import OnlineBeatTracker
from livedance.audio.features import CSCC, MFCC
from livedance.audio.musicgate import MusicGate
from livedance.frames import Event, Frame, FrameBuilder
from livedance.learn.features import SR
from livedance.live.beatlog import BeatLog
from livedance.live.clock import DanceClock
from livedance.live.control import PoseOverride, ShowState
from livedance.live.dances import Dance, Dances
from livedance.live.measure import CausalStandardiser
from livedance.live.octave import DancedBeats
from livedance.live.pose import PoseBlender
from livedance.live.sections import LevelGate, Section
from livedance.live.style_watch import StyleWatch
from livedance.motion.stream import FootPlanter
from livedance.motion.synthesize import MotionGenerator
from livedance.stream import Stage

__all__ = ["SR", "LiveEngine", "LiveState"]


@dataclass
class LiveState:
    """What the engine knows (for status lines and tests): the latest ``style`` and its
    ``style_confidence``, the ``bpm`` of the last beat, every committed figure, and the style
    decisions as ``(stream time s, style)``."""

    style: str = ""
    style_confidence: float = 0.0
    bpm: float = float("nan")
    figures: list = field(default_factory=list)
    switches: list = field(default_factory=list)


class LiveEngine(Stage):
    """Streaming music-to-dance engine.

    Parameters
    ----------
    model : DanceModel
        With motion models (H^d).
    fps : float
        Output frame rate, Hz.
    style : str, optional
        Dance this style (else the classifier decides, per section).
    scenario, seed : str, int
        The choreography scenario (:data:`~livedance.learn.decode.SCENARIOS`) and its seed.
    read_ahead : float
        Seconds the analysis runs ahead of the output clock (0 for a live room).
    method, variation : str, float
        The motion generator's (``"mlpg"``/``"thesis"``, random variation).
    style_seconds : float
        Length of the style windows, s.
    lead : int
        Beats before a figure's start at which it is decided (at least the motion's one-beat
        tail + one beat of margin; more at fast tempi, so that the decision margin and the
        generation time fit: 4 beats at 200 BPM).
    ease : float
        Seconds over which the dance clock catches up with a new beat.
    threaded : bool
        Decide figures and generate their motion in a worker thread; the output is the same.
    recheck_seconds : float
        Re-classify the style every this many seconds of a section (0: never).
    switch_confidence, switch_windows : float, int
        A re-check votes for another style when its confidence is at least this; that many
        votes in a row change the dance.
    silence_db : float
        Hops quieter than this RMS level (dB re full scale) are silence.
    gap_seconds : float
        Silence that long ends a section (>= 1 s).
    rhythm_weight : float
        Weight of the classifier's tempo-and-meter term in the style windows (2: an 8-s
        window's MFCCs say less than a whole piece's; ``bench/live_styles.py``).
    settle_seconds : float
        The tracker's beats of a section's first seconds (it is still locking on) do not
        enter the rhythm term.
    fit_beats : int
        Beats in the dance clock's line past the last beat (2: the last beat interval;
        ``bench/live_tempo.py``), where ``lock`` is ``None``.
    lock : tuple of (float, float, float, int) or None
        The dance clock follows the beats through a phase-locked loop
        (:class:`~livedance.live.clock.DanceClock`'s ``lock``: phase gain, tempo gain,
        tolerance in periods, beats that must agree on a new phase).  The default (0.8, 0.6,
        0.15, 1) takes 80 % of a beat's offset from its prediction into the phase and 60 %
        into the period, so one beat the tracker put a frame or two off moves the next beats
        less than the line through the last two beats did, while a turntable's speed-up is
        still followed (with 25 % the period lagged it: 25 % of its beats within 0.1 beat,
        against 95 %); a beat more than 15 % of a period off is followed at once.
        ``None``: the line (``fit_beats``).  ``bench/accents.py``, ``bench/live_tempo.py``
        (docs/live.md, "Accents on the beat").

    ``process_online(block)`` → the new :class:`~livedance.frames.Frame` s (output times up to
    the analysed time minus ``read_ahead``); ``finish()`` → the remaining frames;
    ``process(y)`` the whole signal; ``reset()``.  ``sections`` and ``dances`` record what
    happened.
    """

    BLEND_S = 0.5  #: seconds over which the pose moves into a new dance or the rest pose
    #: decisions at stream time ``T`` use the beats up to ``T - DECIDE_MARGIN``: by then every
    #: such beat is reported and the measure features up to it computed (0.26 s latency), so
    #: what is decided by ``T`` does not depend on how the stream was cut into blocks
    DECIDE_MARGIN = 0.5
    GENERATE_S = 0.35  #: seconds allowed to decide a figure and generate its motion
    #: the octave a section's style is danced in (:mod:`livedance.live.octave`) is reviewed
    #: this often (s) from its first beats on, and at every style decision
    OCTAVE_REVIEW_S = 4.0
    #: the style and measure features are computed on at least this many samples at once
    #: (93 ms: a quarter of their per-call cost at 512-sample blocks); the measure frame of
    #: a beat is then ready 0.35 s after it, within :attr:`DECIDE_MARGIN`, so no decision
    #: waits for it and the frames are the same (``tests/test_live_engine.py``) — at any
    #: time of a piece, since the model reads the frames at their own rate
    #: (:func:`~livedance.learn.features.model_fps`, 99.77 / 5 fps)
    FEATURE_BLOCK = 2048
    #: while the music goes on (:attr:`~livedance.live.sections.LevelGate.steady`: the music
    #: gate open in a section, nothing held) the level is judged on every block but the beats
    #: and the music gate are analysed on at least this many samples at once; the frames are
    #: still made on every block, from the samples received, with the analysis at most this
    #: far behind them: the dance clock uses only the beats
    #: :attr:`~livedance.live.clock.DanceClock.BEAT_MARGIN` behind a frame (reported within
    #: 50 ms), the decisions those :attr:`DECIDE_MARGIN` behind.  Everything that may open the
    #: gate, start or end a section (the gate closed or its close held, a level change held),
    #: show control and a Link session's beats are analysed on every block, as received.  What
    #: the music gate's close and the figures decided meanwhile bring (their events) comes
    #: with the frames of the block that analysed it, at most this much later
    ANALYSIS_BLOCK = 2048

    def __init__(self, model, fps: float = 60.0, style: str | None = None,
                 scenario: str = "best", seed: int = 0, read_ahead: float = 0.0,
                 method: str = "mlpg", variation: float = 0.5, style_seconds: float = 8.0,
                 lead: int = 3, ease: float = 0.4, threaded: bool = False,
                 recheck_seconds: float = 16.0, switch_confidence: float = 0.8,
                 switch_windows: int = 2, silence_db: float = -50.0, gap_seconds: float = 2.0,
                 rhythm_weight: float = 2.0, settle_seconds: float = 5.0, fit_beats: int = 2,
                 lock: tuple[float, float, float, int] | None = (0.8, 0.6, 0.15, 1)):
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
        self.fixed_style, self.read_ahead = style, float(read_ahead)
        self.skeleton = model.skeleton()
        self.generator = MotionGenerator(self.skeleton, model.motions(), fps=fps, method=method,
                                         variation=variation, seed=seed)
        self.tracker = OnlineBeatTracker(SR, keep=64)
        self.musicgate = MusicGate(SR)
        self.mfcc_ext, self.cscc_ext = MFCC(SR), CSCC(SR)
        self.gate = LevelGate(SR, silence_db, gap_seconds)
        self.gate.hold = True
        self.log = BeatLog()
        self.danced = DancedBeats(self.log)
        self.measure = CausalStandardiser(int(model.config["pool"]))
        self.watch = StyleWatch(model, self.mfcc_ext.fps, style_seconds, recheck_seconds,
                                switch_confidence, switch_windows, rhythm_weight,
                                settle_seconds)
        self.clock = DanceClock(self.danced.log.times, self.gate.starts, self.fps, self.read_ahead,
                                ease, fit_beats, lock=lock, heard=self.danced.log.heard)
        self.choreography = Dances(model, self.generator, self.danced.log, self.measure,
                                   self.clock,
                                   style, scenario, seed, self.read_ahead, lead,
                                   self.DECIDE_MARGIN, self.GENERATE_S, threaded)
        self.pose = PoseBlender(self.skeleton, self.BLEND_S)
        self.planter = FootPlanter(self.skeleton, self.fps,
                                   floor_radius=2.0 * self.generator.floor_radius)
        self.builder = FrameBuilder(self.skeleton, self.fps)
        self.inbox = self.follow = None  # show control (attach_control)
        self._given_style = style
        self._override = PoseOverride(self.BLEND_S, self.pose.rest_at)
        self.reset()

    # ------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Start a new stream."""
        for part in (self.tracker, self.musicgate, self.mfcc_ext, self.cscc_ext, self.gate,
                     self.measure, self.watch, self.clock, self.choreography, self.pose,
                     self.planter, self.builder):
            part.reset()
        self.log.clear()
        self.danced.reset()
        self.samples = 0  # samples analysed
        self.received = 0  # samples received whose level was judged (whole hops)
        self._ended = False  # finish() has analysed the last samples
        self._unanalysed: list[np.ndarray] = []  # received samples the analysis waits for
        self._n_unanalysed = 0
        self._unjudged = np.zeros(0, dtype=np.float32)  # samples of the level's partial hop
        self._unfeatured: list[np.ndarray] = []  # analysed samples the features wait for
        self._n_unfeatured = 0
        self._origin = 0.0  # where the analysis last started afresh (a section after a pause)
        self._sec = 0  # the section the decisions are at
        self._n_out = 0  # output frames emitted
        self._pending: list[Event] = []  # decided since the last frame built
        self.show = ShowState()
        self._override.reset()

    def close(self) -> None:
        """Stop the worker thread (``threaded``)."""
        self.choreography.close()

    @property
    def time(self) -> float:
        """Stream time analysed so far (s)."""
        return self.samples / SR

    @property
    def beats(self) -> np.ndarray:
        """Beat times tracked so far ``(n,)`` s (a view; never revised).  The dance counts the
        danced beats instead (:attr:`danced` ``.log``: every other one where halved, and the
        beats filled in where the tracker missed one), and so do :attr:`start_beat`,
        :attr:`ref_beat` and the figures' beats."""
        return self.log.t

    @property
    def beat_in_bar(self) -> np.ndarray:
        """The tracker's bar position of each beat ``(n,)`` (1 = downbeat)."""
        return self.log.beat_in_bar.view()

    @property
    def X(self) -> np.ndarray:
        """Measure features heard so far ``(n, 36)`` at the model rate (a view)."""
        return self.measure.X

    @property
    def sections(self) -> list[Section]:
        return self.gate.sections

    @property
    def dances(self) -> list[Dance]:
        return self.choreography.dances

    @property
    def state(self) -> LiveState:
        """What the engine knows now."""
        bpm = float(self.log.bpm[len(self.log) - 1]) if len(self.log) else float("nan")
        return LiveState(self.watch.style, self.watch.confidence, bpm,
                         self.choreography.figures, self.watch.switches)

    @property
    def style(self) -> str | None:
        """The style being danced (or decided for the current section), else ``None``."""
        d = self.choreography.current
        if d is not None:
            return d.style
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
        """First beat of the latest dance (an index of the danced beats, ``danced.log``)."""
        return self.dances[-1].start_beat if self.dances else None

    @property
    def ref_beat(self) -> int | None:
        """The danced beat whose bar position placed the latest dance."""
        return self.dances[-1].ref_beat if self.dances else None

    # ------------------------------------------------------------------------------------
    def process_online(self, block: np.ndarray) -> list[Frame]:
        """Feed a block of mono samples at :data:`SR`; return the frames now due."""
        block = np.ascontiguousarray(block, dtype=np.float32).ravel()
        commands = self.inbox.take() if self.inbox is not None else []
        if commands or self.show.forced is not None:
            # commands act at the time the blocks before them were analysed up to
            if self._analyse_received():
                self._decide(final=False)
            self.apply_control(commands)
        # the level first; its changes are applied in time order with the music gate's
        # decisions (held until the analysis reaches them), so no block size changes them;
        # the analysis goes as far as the level was judged (whole hops), so that a section's
        # start is known before any sample of it is analysed
        self.gate.process_online(block)
        x = np.concatenate([self._unjudged, block]) if len(self._unjudged) else block
        n = self.gate.heard - self.received
        if n:
            self._unanalysed.append(x[:n].copy())  # the caller may reuse its buffer
            self._n_unanalysed += n
        self._unjudged = x[n:].copy()
        self.received = self.gate.heard
        # while the music goes on, the analysis runs on at least ANALYSIS_BLOCK samples at
        # once; on every block when the music gate may open or a section start or end
        if self._n_unanalysed >= self.ANALYSIS_BLOCK or not self.gate.steady or \
                self.follow is not None or self.show.forced is not None:
            self._analyse_received()
        return self._advance(final=False)

    def _analyse_received(self) -> bool:
        """Analyse the samples received and not analysed yet (``True``: there were some)."""
        if not self._n_unanalysed:
            return False
        block = self._unanalysed[0] if len(self._unanalysed) == 1 else \
            np.concatenate(self._unanalysed)
        self._unanalysed, self._n_unanalysed = [], 0
        # after a pause the analysis starts afresh where the music does, so a piece is heard
        # as by a fresh engine however long the night has been
        a, base = 0, self.samples
        for sample in self.gate.held_starts():
            c = min(max(sample - base, 0), len(block))
            self._analyse(block[a:c])
            self._pending += self.gate.release(sample / SR)
            self._features()  # all of it, before the decisions and the fresh start
            self._decisions(self.time)  # what ended before it, on what was heard
            self._restart(sample)
            a = c
        self._analyse(block[a:])
        return True

    def finish(self) -> list[Frame]:
        """End of stream: decide and emit what is left (up to the last analysed time)."""
        self._analyse_received()
        self._analyse(self._unjudged)  # the last partial hop: no section can start in it
        self._unjudged = self._unjudged[:0]
        self._ended = True
        F = self.tracker.onset.finish()
        self._heard(self.tracker.process_frames(F),
                    self.musicgate.process_frames(F, self.tracker.last_activation))
        self._features()
        if self.fixed_style is None:
            self.watch.add(self.mfcc_ext.finish())
        self.measure.process_online(self.cscc_ext.finish())
        self._pending += self.gate.release(math.inf)
        return self._advance(final=True)

    def _analyse(self, piece: np.ndarray) -> None:
        """Beats, the music gate and the features of the next samples."""
        if not len(piece):
            return
        F = self.tracker.onset.process_online(piece)
        beats = self.tracker.process_frames(F)
        music = self.musicgate.process_frames(F, self.tracker.last_activation)
        self.samples += len(piece)
        self._heard(beats, music)
        self._unfeatured.append(piece)
        self._n_unfeatured += len(piece)
        if self._n_unfeatured >= self.FEATURE_BLOCK:
            self._features()

    def _features(self) -> None:
        """The style and measure features of the analysed samples waiting for them."""
        if not self._n_unfeatured:
            return
        x = self._unfeatured[0] if len(self._unfeatured) == 1 else \
            np.concatenate(self._unfeatured)
        self._unfeatured, self._n_unfeatured = [], 0
        if self.fixed_style is None:  # MFCCs serve only the style windows
            m = self.mfcc_ext.process_online(x)
            if len(m):
                self.watch.add(m)
        self.measure.process_online(self.cscc_ext.process_online(x))

    def _heard(self, beats: list, music: np.ndarray) -> None:
        """Keep the tracker's new beats and apply the music gate's decisions (stream times)."""
        if self.follow is not None:  # the Link session's beats instead (--link-follow)
            beats = self.follow.beats(self.time, self.gate.music, self.meter)
        elif self._origin:
            beats = [replace(b, time=b.time + self._origin) for b in beats]
        self.log.add(beats)
        if len(music):
            music = music.copy()
            music["time"] += self._origin
            self._pending += self.gate.apply_music(music)
        # every decision up to the analysed time is in (each is stamped with the end of the
        # audio it heard): the level's changes up to it follow, in time order
        self._pending += self.gate.release(self.samples / SR)

    def _restart(self, sample: int) -> None:
        """The analysis starts afresh at stream sample ``sample`` (a section after a pause)."""
        self._origin = sample / SR
        for part in (self.tracker, self.musicgate, self.mfcc_ext, self.cscc_ext, self.measure):
            part.reset()
        self.watch.restart(self._origin)

    # ------------------------------------------------------------------------------------
    def _decisions(self, T: float, final: bool = False) -> None:
        """The provisional style, the style windows and section ends, in stream-time order, up
        to stream time ``T`` (s)."""
        auto = self.fixed_style is None and self.show.forced is None
        while self._sec < len(self.sections):
            s = self.sections[self._sec]
            w = None if self.fixed_style is not None else self.watch.window_end(s)
            t_check = None if w is None else w + 1.0  # beats up to w are reported by then
            t_prov = None if s.tried else \
                self.watch.provisional_time(s, self.beats, self.DECIDE_MARGIN) if auto else \
                self.watch.first_beats_time(s, self.beats, self.DECIDE_MARGIN)
            if t_prov is not None and t_prov <= T and (t_check is None or t_prov < t_check) \
                    and t_prov < s.end:
                self._catch_up(t_prov, T)
                s.tried = True
                s.octave_at = t_prov + self.OCTAVE_REVIEW_S  # reviewed from now on
                if not auto:  # a given or forced style: only its octave
                    self._octave(s, t_prov)
                elif self.watch.provisional(s, t_prov, self.beats, self.log.meters.view()):
                    self._octave(s, t_prov)
                    s.note_style(t_prov)
                    self._pending.append(Event("style", t_prov, {
                        "section": self._sec, "style": s.style,
                        "confidence": float(s.confidence), "verdict": "provisional",
                        "danced": s.style, "votes": 0}))
                    self.choreography.pending_from = (t_prov, 0.0, False)
            elif s.octave_at <= T and s.octave_at < s.end and \
                    (t_check is None or s.octave_at < t_check):
                t = s.octave_at
                self._catch_up(t, T)
                self._octave(s, t)
                s.octave_at = t + self.OCTAVE_REVIEW_S
            elif t_check is not None and t_check <= T:
                self._catch_up(t_check, T)
                self._style_window(s, w, t_check)
                s.note_style(t_check)
                self._octave(s, t_check)
            elif s.end <= T:
                self._catch_up(s.end, T)
                self.choreography.end(s.end, s)
                self.danced.set_stride(1, s.end)  # the next piece is judged afresh
                self._sec += 1
            else:
                break
        self.danced.pass_on(None if final else T)
        if not final and self.fixed_style is None:
            cur = self.sections[self._sec] if self._sec < len(self.sections) else None
            self.watch.trim(T, cur)

    def _style_window(self, s: Section, w: float, t: float) -> None:
        """The style window ending at ``w`` (judged at stream time ``t``): the first sets the
        section's style, a switch ends the dance and a new one waits."""
        if self.show.forced is not None:  # a forced style: the windows are not judged
            s.checks += 1
            return
        verdict = self.watch.judge(s, w, self.beats, self.beat_in_bar)
        if self.watch.judged == w:
            self._pending.append(Event("style", w, {
                "section": self._sec, "style": self.watch.style,
                "confidence": float(self.watch.confidence), "verdict": verdict or "",
                "danced": s.style, "votes": s.votes}))
        ch = self.choreography
        if verdict == "first":  # placed from the verdict's time, as the data allow then
            ch.pending_from = (t, 0.0, False)
        elif verdict == "switch":
            ch.end(t)
            ch.pending_from = (t, 0.0, True)  # placed from the decision, cutting

    def _catch_up(self, t: float, now: float) -> None:
        """Start a dance and commit figures as far as the data at stream time ``t`` allow
        (``now``: the stream time of the decisions)."""
        self.danced.pass_on(t)
        self.choreography.catch_up(t, now, self._sec, self.sections)

    def _octave(self, s: Section, t: float) -> None:
        """The octave section ``s``'s style is danced in, from the tracked tempo at stream
        time ``t`` (the median of its last 8 beat intervals up to ``t - DECIDE_MARGIN``; the
        tracker's own tempo at a beat is that of its most probable state, which while it
        locks on is often twice what its beats keep): every other tracked beat when half that
        tempo is the more probable tempo of the style
        (:meth:`~livedance.learn.style.StyleClassifier.octave`; :mod:`livedance.live.octave`)."""
        style = self.fixed_style or s.style
        b = self.beats
        b = b[(b >= s.heard_from) & (b <= t - self.DECIDE_MARGIN)][-9:]
        if not style or len(b) < 3:
            return
        bpm = 60.0 / max(float(np.median(np.diff(b))), 1e-3)
        self.danced.set_stride(2 if self.model.style.octave(style, bpm) == 0.5 else 1, t, bpm)

    @property
    def now(self) -> float:
        """Stream time of the decisions and the frames (s): the samples received (the
        analysis may be up to :attr:`ANALYSIS_BLOCK` behind; all at the end)."""
        return self.time if self._ended else self.received / SR

    def _decide(self, final: bool) -> None:
        """The decisions, the dance's start and its figures up to :attr:`now`: what they use
        (the beats :attr:`DECIDE_MARGIN` before, the features and style windows of those) is
        analysed by then, so they are taken as if the analysis had kept up."""
        now = self.now
        self._decisions(now, final)
        t_dec = None if final else now
        if self._sec < len(self.sections):
            self.choreography.maybe_start(t_dec, self._sec, self.sections[self._sec])
        self.choreography.step(t_dec, now)

    def _advance(self, final: bool) -> list[Frame]:
        self._decide(final)
        t_out = self.now - (0.0 if final else self.read_ahead)
        n_due = int(np.floor(t_out * self.fps + 1e-9)) + (1 if final else 0)
        if n_due <= self._n_out:
            return []
        t = np.arange(self._n_out, n_due) / self.fps
        self._n_out = n_due
        return self._frames(t)

    def _frames(self, t: np.ndarray) -> list[Frame]:
        """The frames at output times ``t (n,)`` s."""
        clock, tempo, sec = self.clock.advance(t)
        self.choreography.ensure(clock, self.now)
        ta = t + self.read_ahead  # the analysis time each frame may use
        dpose, dlift, did, labels, style, meter, bib = self.choreography.poses(
            clock, sec, ta, self.skeleton.n_dof, self.meter)
        fin = np.isfinite(clock)
        standing = np.zeros(len(t), dtype=bool)
        first = int(sec[fin].min()) if fin.any() else len(self.sections)
        for i in range(max(first, self.sections.start), len(self.sections)):
            s = self.sections[i]  # no beats before the music gate opened, or after the music
            standing |= fin & (sec == i) & (ta < s.music_from)
            if math.isfinite(s.end):
                standing |= fin & (sec == i) & (ta >= s.end) & (did < 0)
        for i in np.flatnonzero(fin & ~standing & (style == "")):
            if self.sections.start <= sec[i] < len(self.sections):
                style[i] = self.fixed_style or self.sections[sec[i]].style_at(ta[i])
        if len(t):
            for s in self.sections[max(first, self.sections.start):]:
                s.forget_styles(ta[-1])
        self.pose.forget_before(self.choreography.first_live)
        angles, lift = self.pose.blend(t, did, dpose, dlift)
        angles = self.planter.process_online(angles, lift)
        angles, labels = self._override.apply(t, angles, labels, self.show.frozen,
                                              self.show.resting)
        stand = standing.any()  # (rare: no copies otherwise)
        if stand:
            clock = np.where(standing, np.nan, clock)
            tempo = np.where(standing, np.nan, tempo)
        # outside a dance a beat's place in its bar is the tracker's (it was 1 for every beat),
        # from the beats the clock of each frame could use (the same however the stream was cut)
        k = np.floor(np.where(np.isfinite(clock), clock, -1.0) + 1e-6).astype(np.int64)
        dl = self.danced.log
        b0 = dl.first
        heard = dl.heard.view()[: len(dl.t)]
        n_b = b0 + np.searchsorted(heard, ta - self.clock.BEAT_MARGIN, side="right")
        free = (bib == 0) & (k >= b0) & (n_b > b0)
        if free.any():
            last = np.minimum(k[free], n_b[free] - 1)
            m = np.maximum(dl.meters.view()[last - b0], 1)
            bib[free] = (dl.beat_in_bar.view()[last - b0] - 1 + (k[free] - last)) % m + 1
            meter[free] = m
        if stand:
            bib = np.where(standing, 0, bib)
        events = [()] * len(t)
        self._pending += self.choreography.take_events()
        if self._pending and len(t):  # what was decided since the last frame, on the next
            events[0], self._pending = tuple(self._pending), []
        return self.builder.build(
            t, angles, labels.astype(str), np.where(np.isfinite(clock), clock, -1.0),
            np.where(bib == 0, 1, bib), np.where(np.isfinite(tempo), tempo, 0.0),
            style.astype(str), meter, events=events)

    # ==== show control (livedance/live/control.py): applied at block boundaries ==========
    def attach_control(self, inbox=None, follow=None) -> None:
        """Steer the engine from outside: ``inbox`` (a
        :class:`~livedance.live.control.ControlInbox`) is emptied at every block boundary and
        its commands applied (:meth:`apply_control`); with ``follow`` (a
        :class:`~livedance.sinks.link.LinkFollow`) its beats replace the tracker's."""
        self.inbox, self.follow = inbox, follow

    def apply_control(self, commands) -> None:
        """Apply show-control commands at analysed time :attr:`time` (see
        :mod:`livedance.live.control`): ``style`` (a code: the current dance ends with the
        figures it has decided and one of that style starts on the next bar line, and the
        style windows are no longer judged; ``auto``: the classifier's votes decide again, or
        the style the engine was given), ``freeze``/``rest`` (the pose shown), ``variation``
        (figures made from now on), ``scenario`` (from the next dance, which starts as for a
        style change), ``tap`` (a tempo hint to the tracker once 3 taps give a tempo)."""
        sh, ch = self.show, self.choreography
        for c in commands:
            if c.kind == "style":
                self._force_style(None if c.value == "auto" else str(c.value))
            elif c.kind == "freeze":
                sh.frozen = bool(c.value)
            elif c.kind == "rest":
                sh.resting = bool(c.value)
            elif c.kind == "variation":
                self.generator.variation = float(c.value)
            elif c.kind == "scenario" and c.value != ch.scenario:
                ch.scenario = str(c.value)
                d = ch.current
                if d is not None:
                    self._force_style(d.style, restart=True)
            elif c.kind == "tap":
                bpm = sh.tap(c.received)
                if bpm is not None:
                    self.tracker.hint_tempo(bpm)
            sh.applied += 1
            sh.latency.append(time.perf_counter() - c.received)
        if sh.forced is not None:  # pieces that begin later dance the forced style too
            for s in self.sections[self._sec:]:
                s.style, s.votes, s.candidate = sh.forced, 0, ""
                s.note_style(self.time)

    def _force_style(self, style: str | None, restart: bool = False) -> None:
        """Dance ``style`` from the first bar line its dance can be ready for, cutting the
        current dance of another style short there (``None``: give the choice back);
        ``restart``: start a new dance even in the same style, after the decided figures."""
        sh, ch = self.show, self.choreography
        if style is None:
            sh.resting = False
            if self._given_style is None:
                sh.forced = None
                return
            style = self._given_style  # an engine given a style goes back to it
        sh.forced, sh.resting = style, False
        self.fixed_style = ch.fixed_style = None  # the sections' styles rule from now on
        for s in self.sections[self._sec:]:
            s.style, s.votes, s.candidate = style, 0, ""
            s.note_style(self.time)
        if self._sec < len(self.sections):
            s = self.sections[self._sec]
            self._octave(s, self.time)
        d = ch.current
        if d is not None and d.style != style:  # cut short at the new dance's first bar line
            ch.end(self.time)
            ch.pending_from = (self.time, 0.0, True)
        elif d is None or restart:  # after the figures decided
            if d is not None:
                ch.end(self.time)
            prev = [x.end_beat or 0.0 for x in self.dances if x.section == self._sec]
            ch.pending_from = (self.time, max(prev) if prev else 0.0, False)
