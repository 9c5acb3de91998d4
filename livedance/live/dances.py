"""The dances of a live stream: one per section and style, figure by figure, on the beat.

A dance starts on a bar line a few beats after its section's style is known.  Its figures are
decided ``lead`` beats before they start (:class:`~livedance.learn.online.OnlineChoreographer`:
the motion must bend into them), from the music heard up to then, and each figure's motion is
made on the beat grid as soon as it is decided (:class:`~livedance.motion.stream.MotionStream`),
continuing on the floor where the previous dance left off.  When the music stops, the dance
finishes its bar and ends; when the style changes it ends with the figures already decided.

Each decision is stamped with the stream time it became possible (its horizon beat +
``decide_margin``): frames read the motion as it was then, so what a frame shows never depends
on how the stream was cut into blocks.  With ``threaded`` the decisions and the motion are made
in a worker thread (a 16-beat figure's MLPG takes ~0.1 s: on stage it must not hold up the
frames); the frames only read motion that is final, and wait for the worker if it is late.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from livedance.frames import Event
from livedance.history import Record
from livedance.learn.online import OnlineChoreographer
from livedance.live.beatlog import BeatLog
from livedance.live.clock import DanceClock
from livedance.live.measure import CausalStandardiser
from livedance.live.sections import Section
from livedance.motion.stream import MotionStream
from livedance.motion.synthesize import MotionGenerator

__all__ = ["Dance", "Dances"]


@dataclass
class Dance:
    """One style's dance within a section.

    Attributes
    ----------
    style : str
    meter : int
    section : int
        The section it belongs to.
    start_beat : int
        Its first beat: a bar line of ``meter``, placed from the bar position the tracker gave
        at ``ref_beat``.
    ref_beat : int
    choreo : OnlineChoreographer
    motion : MotionStream
    end_beat : float or None
        Where it ends (the end of its last figure, or where the music stopped), once ended at
        stream time ``t_end``.
    pushes : list of (float, float)
        ``(stream time, beat readable from then on)`` of each decision.
    seen : int
        Usable beats the figures have been decided with.
    fed_frames, fed_beats : int
        Measure frames and beats given to ``choreo`` so far.
    id : int
        Its number among the stream's dances.
    origin : float
        Where the analysis of its section started (s): the measure frames and the beat
        times its choreographer reads count from there.
    keep_tau : float
        Decisions stamped before it are no longer read (but the last of them).
    since : float
        Stream time (s) by which the data that placed it were in: no decision of it is
        stamped earlier (its first figure may be decided from beats before that).
    """

    style: str
    meter: int
    section: int
    start_beat: int
    ref_beat: int
    choreo: OnlineChoreographer
    motion: MotionStream
    end_beat: float | None = None
    t_end: float = math.inf
    pushes: list = field(default_factory=list)
    seen: int = 0
    fed_frames: int = 0
    fed_beats: int = 0
    id: int = 0
    keep_tau: float = -math.inf
    origin: float = 0.0
    since: float = -math.inf


class Dances:
    """The dance lifecycle: start, figure decisions (in a worker thread or not), end.

    Parameters
    ----------
    model : DanceModel
    generator : MotionGenerator
    beats : BeatLog
        The stream's beats (read).
    measure : CausalStandardiser
        The stream's measure features (read).
    clock : DanceClock
        Its line fits place the bar a stopping dance finishes.
    fixed_style : str or None
        Dance this style (else each section's decided style).
    scenario, seed : str, int
        The choreography scenario and its random seed.
    read_ahead : float
        Seconds the analysis runs ahead of the output.
    lead : int
        Beats before a figure's start at which it is decided (more at fast tempi).
    decide_margin : float
        Decisions at stream time ``T`` use the beats up to ``T - decide_margin``.
    generate_s : float
        Seconds allowed to decide a figure and generate its motion.
    threaded : bool
        Decide and generate in a worker thread.

    Attributes
    ----------
    dances : Record of Dance
        The dances, indexed from the stream's first (the last 16+ kept).
    current : Dance or None
        The dance figures are being decided for.
    pending_from : tuple of (float, float, bool) or None
        ``(stream time, earliest beat, cut)`` of the new dance a style decision asked for:
        with ``cut`` (a change of style) it is placed as a section's first dance is and cuts
        the one it replaces short at its start; else it waits for the earliest beat.
    figures : Record of Segment
        The committed figures (the last 4096+ kept).
    events : list of Event
        ``"figure"`` events of the decisions not yet handed on (:meth:`take_events`).
    """

    def __init__(self, model, generator: MotionGenerator, beats: BeatLog,
                 measure: CausalStandardiser, clock: DanceClock, fixed_style: str | None,
                 scenario: str, seed: int, read_ahead: float, lead: int, decide_margin: float,
                 generate_s: float, threaded: bool):
        self.model, self.generator = model, generator
        self.beats, self.measure, self.clock = beats, measure, clock
        self.fixed_style, self.scenario, self.seed = fixed_style, scenario, seed
        self.read_ahead, self.lead = float(read_ahead), int(lead)
        self.decide_margin, self.generate_s = float(decide_margin), float(generate_s)
        self.threaded = bool(threaded)
        self._pool: ThreadPoolExecutor | None = None
        self.reset()

    def reset(self) -> None:
        self.wait()
        self.dances: Record = Record(16)
        self.current: Dance | None = None
        self.pending_from: tuple[float, float, bool] | None = None
        self.figures: Record = Record(4096)
        self._live = 0  # the first dance that can still be shown
        self.events: list[Event] = []
        self._job = None
        if self.threaded and self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="livedance-choreo")

    def close(self) -> None:
        """Stop the worker thread."""
        if self._pool is not None:
            self.wait()
            self._pool.shutdown(wait=True)
            self._pool = None

    def wait(self) -> None:
        """Wait for the worker's decision in flight (re-raising its error here)."""
        job = getattr(self, "_job", None)
        if job is not None:
            self._job = None
            job.result()

    def take_events(self) -> list[Event]:
        """The decisions' events since the last call (safe while the worker decides)."""
        n = len(self.events)
        out = self.events[:n]
        del self.events[:n]
        return out

    def usable(self, t: float | None) -> int:
        """Number of beats a decision at stream time ``t`` may use."""
        return self.beats.usable(t, self.decide_margin)

    # ------------------------------------------------------------------------------------
    def maybe_start(self, t: float | None, sec: int, s: Section) -> None:
        """Create section ``s``'s (index ``sec``) dance.

        A section's first dance starts on the first bar line after the beat its first figure's
        motion can be ready for: the figure is decided when the dance is placed (from the last
        beat usable at the style decision) and made within ``generate_s``, and that beat is
        predicted on the tracker's tempo.  So does one a change of style placed (the
        classifier's or show control's: ``cut`` in :attr:`pending_from`), cutting the dance
        it replaces short there.  A restart in the same style (a new scenario) starts on the
        first bar line at least ``lead + 1`` beats after the beat one bar past the decision,
        and not before the previous dance's decided figures end (``pending_from``)."""
        if self.current is not None:
            return
        style = self.fixed_style or s.style
        if not style or (t is not None and t > s.end):
            return
        if not math.isfinite(s.music_from) or (t is not None and t < s.music_from):
            return  # only music with a beat is danced
        if not self.model.style_labels(style):
            return  # music-only style: stand
        t_ref, earliest, cut = (s.start, 0.0, False) if self.fixed_style is not None else \
            (self.pending_from or (s.start, 0.0, False))
        if self.fixed_style is not None and self.dances and self.dances[-1].section == sec:
            return  # a fixed style dances once per section
        n = self.usable(t)
        b, b0 = self.beats.upto(n)
        j0 = b0 + int(np.searchsorted(b, s.start, side="left"))
        meter = int(self.model.meters.get(style, 4))
        # a section's first dance starts on the first bar line the motion can be ready for,
        # from the third beat of its music and the last beat the decision could use on (the
        # tracker's bar position as it stands); so does a change of style, which cuts the
        # dance it replaces short there (shown up to it, the pose blended over) rather than
        # wait for the figures it had decided; a restart (a new scenario) a bar after the
        # last beat by the decision
        quick = not (self.dances and self.dances[-1].section == sec)
        cut = cut and not quick
        asap = quick or cut
        if asap:
            ref = self.usable(t_ref) - 1  # the data at the decision, whatever the blocks
            # the third beat of its music (a section the music gate started heard it from
            # before the opening: Section.heard_from)
            i0 = max(b0 + int(np.searchsorted(b, s.heard_from, side="left")) + 2, ref)
        else:
            ref = b0 + int(np.searchsorted(b, t_ref, side="right")) - 1  # the last beat by then
            i0 = max(j0 + 3, ref) + meter
        if n <= i0:
            return
        bib, meters, bpm = self.beats.beat_in_bar, self.beats.meters, self.beats.bpm
        pos = (int(bib[i0]) - 1) % meter if int(meters[i0]) == meter else 0
        period = 60.0 / float(bpm[i0]) if len(self.beats) and bpm[i0] > 0 else 0.5
        # decided early enough at fast tempi too: the decision margin, the motion's one-beat
        # tail and the time to generate a figure (~0.1 s) must fit before it starts
        ready = int(math.ceil((self.decide_margin + self.generate_s) / period)) + 1
        lead = ready if asap else max(self.lead, ready)
        t_i0 = float(b[i0 - b0])
        since = max(t_ref, t_i0 + self.decide_margin)  # when the data placing it are in
        if asap:
            # the first figure is decided when the dance is placed: its motion is ready
            # ``generate_s`` later, so the dance may start on the first beat predicted after
            # that (on the tracker's tempo or the last beat interval, whichever is faster: its
            # first seconds' tempo is often half); the later figures keep ``lead`` beats
            step = min(period, t_i0 - float(b[i0 - b0 - 1])) if i0 - b0 >= 1 else period
            first = i0 + max(1, int(math.ceil((since + self.generate_s - t_i0)
                                              / max(step, 0.1))))
        else:
            first = i0 + lead + 1
        start = max(first, j0, int(math.ceil(earliest - 1e-9)))
        start += (-(pos + start - i0)) % meter  # onto a bar line
        la = int(np.floor(self.read_ahead / period)) - lead
        k = len(self.dances)
        la = max(la, -64)
        choreo = OnlineChoreographer(self.model, style, la, self.scenario, self.seed + k)
        # it reads the stream from a few beats before its first decision's horizon on
        fb = max(b0, start + min(la, 0) - 16)
        frames, f_start = self.measure.frames.snapshot()
        ff = max(f_start, int(np.floor((float(b[fb - b0]) - s.origin) * self.model.fps)) - 2)
        choreo.reset(start, frame_offset=ff, beat_offset=fb)
        motion = MotionStream(self.generator)
        if self.dances:  # go on from where the last dance left the dancer on the floor
            last = self.dances[-1].motion
            if cut and last.pushed_beat is not None and start < last.pushed_beat:
                motion.continue_at(last, start)  # where it is cut
            else:
                motion.continue_from(last)
        d = Dance(style, meter, sec, start, i0, choreo, motion, fed_frames=ff, fed_beats=fb,
                  id=k, origin=s.origin, since=since)
        self.dances.append(d)
        self.current = d
        self.pending_from = None

    def decide(self, d: Dance, n: int, t: float, end: int | None = None) -> None:
        """Commit the figures the data allow (at stream time ``t``, the first ``n`` beats
        usable) and generate their motion; with ``end`` the music has stopped: the figures
        left tile the beats up to it.  Each push is stamped with the time its decision became
        possible (its horizon beat + ``decide_margin``, at most ``t``): frames read the motion
        as it was then."""
        la = d.choreo.lookahead
        d.seen = max(d.seen, n)
        X, f0 = self.measure.frames.snapshot()
        beats, b0 = self.beats.upto(n)
        nx, nb = max(f0 + len(X), d.fed_frames), max(n, d.fed_beats)
        segs = d.choreo.process_online(X[d.fed_frames - f0: nx - f0],
                                       beats[d.fed_beats - b0: nb - b0] - d.origin)
        d.fed_frames, d.fed_beats = nx, nb
        if end is not None:
            segs += d.choreo.finish(end)
        for seg in segs:
            d.motion.push(seg.label, seg.start_beat, seg.n_beats)
            h = max(0, seg.start_beat + la)
            tau = min(float(beats[h - b0]) + self.decide_margin, t) if h < n else t
            tau = max(tau, d.since)  # nothing of a dance is readable before it was placed
            pushes = d.pushes + [(tau, d.motion.readable_beat)]
            j = int(np.searchsorted([p[0] for p in pushes], d.keep_tau, side="right")) - 1
            d.pushes = pushes[j:] if j > 0 else pushes  # those frames will still read
            self.figures.append(seg)
            self.events.append(Event("figure", tau, {
                "label": seg.label, "start_beat": int(seg.start_beat),
                "n_beats": int(seg.n_beats), "decided_at": tau, "style": d.style,
                "dance": d.id}))

    def finish(self, d: Dance, t: float) -> None:
        """No more figures for ``d`` from stream time ``t``: all its motion is readable."""
        d.motion.finish()
        if d.pushes:
            d.pushes = d.pushes + [(max(t, d.pushes[-1][0]), d.motion.readable_beat)]

    def catch_up(self, t: float | None, now: float, sec: int, sections: list[Section]) -> None:
        """Start a dance and commit figures as far as the data at stream time ``t`` allow
        (``now``: the analysed time, used for ``t`` ``None``)."""
        if sec < len(sections):
            self.maybe_start(t, sec, sections[sec])
        d = self.current
        if d is not None:
            self.wait()
            self.decide(d, self.usable(t), now if t is None else t)

    def step(self, now: float | None, analysed: float) -> None:
        """Decide what the data at stream time ``now`` allow (``None``: the end of the
        stream), in the worker when ``threaded``; ``analysed``: the stream time analysed."""
        d = self.current
        if d is None:
            return
        final = now is None
        n = self.usable(now)
        if not final and n <= d.seen:
            pass  # no new beat: nothing new can be decided
        elif self.threaded and not final:
            if self._job is None or self._job.done():
                self.wait()
                self._job = self._pool.submit(self.decide, d, n, analysed)
        else:
            self.wait()
            self.decide(d, n, analysed)
        if final:
            self.finish(d, analysed)

    def end(self, t: float, stopped: Section | None = None) -> None:
        """The current dance takes no more figures: it ends where its last figure ends, or,
        when the music has ``stopped``, at the first bar line after its last beat."""
        d = self.current
        self.current = None
        if d is None:
            return
        self.wait()
        ms = d.motion
        d.t_end = t
        if stopped is not None:  # dance to the bar line after the beat the music stopped on
            n = self.usable(t)
            b, b0 = self.beats.upto(n)
            j = b0 + int(np.searchsorted(b, stopped.quiet_from, side="right")) - 1
            at = max(float(self.clock.position(j, stopped.quiet_from)), float(j))
            bars = max(1, int(math.ceil((at - d.start_beat) / d.meter - 1e-9)))
            stop_at = d.start_beat + d.meter * bars
            if len(d.choreo.segments_) or n > 0:  # the figures left, decided now
                self.decide(d, n, t, end=stop_at)
        end = ms.pushed_beat if ms.pushed_beat is not None else float(d.start_beat)
        if stopped is not None:
            end = min(end, stop_at)
        d.end_beat = float(end)
        self.finish(d, t)

    def ensure(self, clock: np.ndarray, analysed: float) -> None:
        """Frames at dance-clock positions ``clock`` are about to be read: if one needs motion
        the worker has not delivered, wait, and decide what the data allow now (what the
        synchronous engine has done by this point)."""
        d = self.current
        if self._job is not None and d is not None and np.isfinite(clock).any() \
                and np.nanmax(clock) > d.motion.readable_beat \
                and np.nanmax(clock) >= d.start_beat:
            self.wait()
            self.decide(d, self.usable(analysed), analysed)

    # ------------------------------------------------------------------------------------
    def poses(self, clock: np.ndarray, sec: np.ndarray, ta: np.ndarray, n_dof: int,
              default_meter: int) -> tuple[np.ndarray, ...]:
        """What each frame of a block shows.

        Parameters
        ----------
        clock, sec : ndarray, shape (n,)
            The frames' dance-clock beat positions (``nan``: none) and sections.
        ta : ndarray, shape (n,)
            The analysis time each frame may use (its time + read-ahead), s.
        n_dof : int
        default_meter : int
            The meter of frames outside a dance.

        Returns
        -------
        pose : ndarray, shape (n, n_dof)
            The dance's pose.
        lift : ndarray, shape (n,)
            Its root lift (m) for the foot planter.
        dance : ndarray of int, shape (n,)
            Which dance each frame shows (-1: none).
        labels, style : ndarray of object, shape (n,)
            Figure and style (``""``: none).
        meter, beat_in_bar : ndarray of int, shape (n,)
            The dance's meter (``default_meter`` else) and the beat's place in its bar (0
            outside a dance).
        """
        n = len(clock)
        dpose = np.zeros((n, n_dof))
        dlift = np.zeros(n)
        did = np.full(n, -1)
        labels = np.full(n, "", dtype=object)
        style = np.full(n, "", dtype=object)
        meter = np.full(n, default_meter)
        bib = np.zeros(n, dtype=int)
        fin = np.isfinite(clock)
        for k in range(max(self._live, self.dances.start), len(self.dances)):
            dn = self.dances[k]
            on = fin & (sec == dn.section) & (clock >= dn.start_beat)
            nxt = self.dances[k + 1] if k + 1 < len(self.dances) else None
            holds = nxt is not None and nxt.section == dn.section  # a dance follows: hold
            if holds:
                on &= clock < nxt.start_beat
            pushes = dn.pushes  # read once (replaced whole by the writer)
            if not pushes or not on.any():
                continue
            taus, tops = np.array(pushes).T
            rows = np.flatnonzero(on)
            idx = np.searchsorted(taus, ta[rows], side="right") - 1
            if idx.min() < 0:  # rows before its first decision read none
                rows, idx = rows[idx >= 0], idx[idx >= 0]
                if not len(rows):
                    continue
            c, top, tr = clock[rows], tops[idx], ta[rows]  # top: readable at that time
            end = np.inf if dn.end_beat is None else dn.end_beat
            past = (dn.t_end <= tr) & (c >= np.minimum(top, end))  # after its figures
            read = np.minimum(c, top)
            a, li, lab = dn.motion.frames(read)
            # later frames read no earlier (the clock and what is readable only go forward)
            dn.motion.keep_from = max(dn.motion.keep_from or -np.inf, float(read.min()) - 1.0)
            dn.keep_tau = max(dn.keep_tau, float(tr.min()))
            if not holds and past.any():
                keep = ~past
                rows, a, li, lab, c, past = rows[keep], a[keep], li[keep], lab[keep], c[keep], \
                    past[keep]
            dpose[rows], dlift[rows], did[rows] = a, li, k
            labels[rows] = np.where(past, "", lab) if holds else lab
            style[rows], meter[rows] = dn.style, dn.meter
            bib[rows] = (np.floor(c).astype(int) - dn.start_beat) % dn.meter + 1
        if fin.any():
            s0 = sec[fin].min()
            self._retire(int(s0), clock[fin & (sec == s0)].min())
        return dpose, dlift, did, labels, style, meter, bib

    def _retire(self, sec: int, clock: float) -> None:
        """Frames from now on are in section ``sec`` or later, at dance-clock positions
        ``clock`` or later in it: forget the motion of the dances that cannot show again."""
        self._live = max(self._live, self.dances.start)
        while self._live < len(self.dances) - 1:
            dn, nxt = self.dances[self._live], self.dances[self._live + 1]
            over = dn.section < sec or (dn.section == sec == nxt.section
                                        and clock >= nxt.start_beat)
            if not over or dn is self.current:
                return
            dn.motion.release()
            dn.choreo.release()
            self._live += 1

    @property
    def first_live(self) -> int:
        """The first dance that can still be shown (earlier ones are retired)."""
        return self._live
