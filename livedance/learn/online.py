"""Choreography decoded figure by figure while the song plays, with bounded lookahead.

The offline decoder (:mod:`livedance.learn.decode`) sees the whole song before it names the
first figure.  A dancer on stage cannot: when a figure ends, the next one must be chosen from
what has been heard.  :class:`OnlineChoreographer` commits one figure at a time.  The figure
starting at beat ``c`` is decided as soon as the music up to beat ``c + lookahead`` has been
heard (``lookahead = 0`` for a live room; a file replayed as live may read ahead), by the same
segmental search as offline on a *window* lattice:

* nodes from ``c`` to ``c + lookahead + max_beats`` (bar lines and in-bar offsets counted from
  the song's first figure, as offline), the beats past the last heard one predicted at the
  recent beat period;
* a segment wholly heard is scored as offline; one heard in part by the prefix likelihood of
  its heard frames (any final state); one not yet begun by its transition and length terms only;
* the previous (committed) figure's bigram row replaces ``π``;
* with bounded lookahead a start/end pose (figure 0) may only be the first figure: the window's
  unheard segments are scored by the prior alone, and the prior prefers one 12-beat pose to
  four figures (the waltz danced live was 81 % pose, W-0 and W-2 in turn).

The scenario's path over the window is computed and only its first figure committed; the
search then moves on from that figure's end.  With ``lookahead=None`` the window is the rest of
the song, and by Bellman's principle the committed figures are exactly the offline best path
(``tests/test_learn_online.py`` checks it).  A stream does not know where the song will end,
so with bounded lookahead the last figure may run past the last beat (a dancer finishing
the figure as the music stops).  The decision for a figure depends only on the
frames and beats up to its horizon, so any way of feeding the stream (block sizes) commits the
same figures.
"""

from __future__ import annotations

import numpy as np

from livedance.history import History, Record
from livedance.learn.decode import SCENARIOS, Segment, build_lattice
from livedance.stream import Stage


class OnlineChoreographer(Stage):
    """Commit figures one at a time from a growing stream of measure features and beats.

    Parameters
    ----------
    model: a trained :class:`~livedance.learn.model.DanceModel`.
    style: the style whose figures are danced.
    lookahead: beats of music after a figure's start that its decision may use (``None`` =
        the whole song: the offline result); negative = decide that many beats *before* the
        figure starts (a live engine must, so that the motion can bend into it).
    scenario: one of :data:`~livedance.learn.decode.SCENARIOS` (``likely``, ``exchangeable``
        and ``transition`` draw from ``seed``'s generator one figure at a time).
    seed: random seed of the drawing scenarios.
    pose_first_only: with bounded lookahead, a start/end pose (a figure ``<style>-0``) may only
        be the first figure (see the module docstring).

    Streaming (:class:`~livedance.stream.Stage`): :meth:`process_online` with the next measure
    frames (``X (k, d)`` at ``model.fps``) and beat times returns the newly committed
    :class:`Segment` s; :meth:`finish` marks the end of the song; :meth:`process` is the
    whole-song form.  ``segments_`` holds every committed figure; ``waits`` counts the figures
    whose decision had to wait for measure frames after its horizon beat had come (the music
    up to that beat is measure frame ``beat time * model.fps``): a live engine's never do, its
    frames of a beat are ready within its decision margin (``tests/test_live_engine.py``).
    """

    def __init__(self, model, style: str, lookahead: int | None = 8, scenario: str = "best",
                 seed: int = 0, pose_first_only: bool = True):
        if scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {scenario!r} (choose from {', '.join(SCENARIOS)})")
        if lookahead is not None and not -64 <= lookahead:
            raise ValueError("lookahead must be >= -64 beats (or None)")
        self.model = model
        self.style = style
        self.lookahead = lookahead
        self.scenario = scenario
        self.seed = seed
        self.pose_first_only = pose_first_only
        self.labels = model.style_labels(style)
        if not self.labels:
            raise ValueError(f"the model has no figures for style {style!r}")
        # start/end poses (figure 0) open a dance only: the lookahead's unheard segments are
        # scored by the prior alone, which favours a 12-beat pose over four figures
        poses = np.array([lab.endswith("-0") for lab in self.labels]) & pose_first_only
        self._poses = poses if not poses.all() else np.zeros_like(poses)
        self.meter = int(model.meters.get(style, 4))
        self.offsets = set(model.positions.get(self.meter, [0]))
        self.max_beats = int(model.choreo.durations_.max())
        self.reset()

    def reset(self, start: int | None = None, frame_offset: int = 0, beat_offset: int = 0
              ) -> None:
        """Forget the stream; the first figure will start at beat ``start`` (default: the first
        beat given with ``beat_in_bar == 1``, else beat 0).  ``frame_offset``/``beat_offset``:
        the index in the song of the first measure frame and beat that will be fed (a
        choreographer joining a stream late is fed only from there)."""
        self.origin = start
        self.cursor = start
        self.prev: int | None = None
        self.segments_: Record = Record(1024)  # the committed figures (the last 1024+)
        self.waits = 0  # figures whose decision waited for frames after its horizon beat
        self._waiting: int | None = None  # the cursor of the decision waiting for frames
        self.rng = np.random.default_rng(self.seed)
        self._groups = (self.model.groups(self.labels) if self.scenario == "exchangeable"
                        else None)
        # what has been heard, indexed from the song's start; with a bounded lookahead what no
        # later decision reads is forgotten (see _forget)
        self._frame_offset = int(frame_offset)
        self._X: History | None = None  # the measure frames heard (rows made on first use)
        self._beats = History(dtype=np.float64)
        self._beats.clear(int(beat_offset))
        self._bib = History(dtype=np.int64)
        self._bib.clear(int(beat_offset))
        self._bib_given = False

    def release(self) -> None:
        """No more figures will be decided: forget the frames and beats heard (the figures
        committed stay in :attr:`segments_`), e.g. a live dance that has ended."""
        self._frame_offset = self.frame0
        self._X = None
        self._beats.clear(self._beats.end)
        self._bib.clear(self._bib.end)

    @property
    def X(self) -> np.ndarray:
        """The measure frames kept ``(T, d)`` (a view; the first is frame :attr:`frame0`)."""
        return self._X.view() if self._X is not None else np.zeros((0, 0))

    @property
    def frame0(self) -> int:
        """Index in the song of the first measure frame kept."""
        return self._X.start if self._X is not None else self._frame_offset

    @property
    def beats(self) -> np.ndarray:
        """The beat times kept ``(n,)`` s (a view; the first is beat ``_beats.start``)."""
        return self._beats.view()

    # ----------------------------------------------------------------------------------
    def process_online(self, X: np.ndarray, beats: np.ndarray,
                       beat_in_bar: np.ndarray | None = None) -> list[Segment]:
        """Feed the next measure frames ``X (k, d)`` (at ``model.fps``) and beats ``(m,)`` s
        (with their bar positions, to find the first downbeat); commit every figure whose
        horizon has now been heard and return them."""
        X = np.asarray(X, dtype=float)
        if self._X is None and X.ndim == 2:
            self._X = History(X.shape[1:], dtype=np.float64, capacity=1024)
            self._X.clear(self._frame_offset)
        if len(X):
            self._X.extend(X)
        self._beats.extend(np.asarray(beats, dtype=float))
        if beat_in_bar is not None:
            self._bib_given = True
            self._bib.extend(np.asarray(beat_in_bar)[: len(beats)])
        if not self._start(final=False):
            return []
        new = self._run(self.X, self.beats, None)
        for g in new:
            self.segments_.append(g)
        return new

    def finish(self, end: int | None = None) -> list[Segment]:
        """The song has ended: the remaining figures tile the beats up to beat ``end``
        (default ``n``: the end of the last beat, as the offline decoder); returns them."""
        if not self._start(final=True):
            return []
        beats = self.beats
        new = self._run(self.X, beats, None)  # what the stream could decide before the end
        new += self._run(self.X, beats, self._beats.end if end is None else int(end))
        for g in new:
            self.segments_.append(g)
        return new

    def process(self, X: np.ndarray, beats: np.ndarray, beat_in_bar: np.ndarray | None = None,
                start: int | None = None, end: int | None = None) -> list[Segment]:
        """Whole-song form: what the stream commits when ``X``/``beats`` come at once and end
        (``start``: first figure's beat, default the first downbeat; ``end``: the last beat)."""
        self.reset(start)
        b = np.asarray(beats, dtype=float)
        if end is not None:
            b = b[: int(end) + 1]
        return self.process_online(X, b, beat_in_bar) + self.finish(end)

    def _start(self, final: bool) -> bool:
        """Place the first figure (at the first downbeat heard) if not done yet; whether the
        stream can decide anything."""
        if self.cursor is not None:
            return True
        n = len(self.beats)
        db = (np.flatnonzero(self._bib.view() == 1) if self._bib_given
              else np.zeros(1 if n else 0, dtype=int))
        if len(db) == 0 and not (final and n):
            return False
        self.origin = self.cursor = self._beats.start + (int(db[0]) if len(db) else 0)
        return True

    # ----------------------------------------------------------------------------------
    def _run(self, X: np.ndarray, beats: np.ndarray, stop: int | None) -> list[Segment]:
        """Decide figures while their horizon is heard; ``stop``: the song's last beat (known
        only once it has ended)."""
        out: list[Segment] = []
        while True:
            c = self.cursor
            if stop is not None and c >= stop:
                break
            if self.lookahead is None:
                if stop is None:
                    break
                horizon = stop
            else:
                horizon = max(0, c + self.lookahead)
                if stop is not None:
                    horizon = min(horizon, stop)
                elif horizon > self._beats.start + len(beats) - 1:
                    break
            seg = self._decide(X, beats, c, horizon, stop)
            if seg is None:
                break
            out.append(seg)
            self.cursor = seg.end_beat
            self._forget()
            X, beats = self.X, self.beats  # what is kept now
        return out

    def _forget(self) -> None:
        """With a bounded lookahead, forget the beats and frames no later decision reads:
        the next decision's window starts at the cursor and its horizon (and the 9 beats of
        its tempo estimate) no earlier than ``lookahead`` beats from it."""
        if self.lookahead is None:
            return
        b = self.cursor + min(self.lookahead, 0) - 16
        if b <= self._beats.start:
            return
        beats = self.beats
        f = int(np.floor(beats[b - self._beats.start] * self.model.fps)) - 2
        self._beats.drop_before(b)
        self._bib.drop_before(b)
        if self._X is not None:
            self._X.drop_before(f)

    def _decide(self, X: np.ndarray, beats: np.ndarray, c: int, horizon: int,
                stop: int | None) -> Segment | None:
        """The first figure of the scenario's path over the window from beat ``c``, heard up
        to beat ``horizon`` (``None`` when the stream must wait for more frames)."""
        m = self.model
        b0, f0 = self._beats.start, self.frame0  # the first beat and frame kept
        heard = beats[: horizon + 1 - b0]
        if stop is not None and horizon >= stop:
            known = None  # the song has ended: every frame is heard
        else:
            known = int(round(heard[-1] * m.fps))
            if known > f0 + len(X):
                if stop is None:  # the features lag the beats: wait
                    if self._waiting != c:
                        self._waiting = c
                        self.waits += 1
                    return None
                known = f0 + len(X)
        win_end = c + max(self.lookahead or 0, 0) + self.max_beats
        if stop is not None:
            win_end = stop if self.lookahead is None else min(win_end, stop)
        last = b0 + len(heard) - 1  # the last beat heard
        if win_end > last:  # beats past the horizon: predicted at the recent period
            period = float(np.median(np.diff(heard[-9:]))) if len(heard) > 1 else 0.5
            extra = heard[-1] + period * np.arange(1, win_end - last + 1)
            bt = np.concatenate([heard, extra])
        else:
            bt = beats[: win_end + 1 - b0]
        lat = build_lattice(X if known is None else X[:max(known - f0, 0)], m.fps, bt,
                            self.meter, c, win_end, self.offsets, self.labels, m.measure,
                            m.choreo, m.config["acoustic_weight"], origin=self.origin,
                            known_frames=known, frame_offset=f0, beat_offset=b0)
        if self.prev is not None and self.lookahead is not None and self._poses.any():
            lat.log_trans[:, self._poses] = -np.inf
            lat.ac[:, self._poses] = -np.inf
        path = self._path(lat)
        if not path:
            return None
        a, e, j = path[0]
        self.prev = j
        return Segment(self.labels[j], int(lat.nodes[a]), int(lat.nodes[e] - lat.nodes[a]))
    def _path(self, lat) -> list[tuple[int, int, int]]:
        sc, prev = self.scenario, self.prev
        if sc == "best":
            return lat.viterbi(prev=prev)
        if sc == "likely":
            return lat.viterbi(prev=prev, rng=self.rng, likely=True)
        if sc == "acoustic":
            return lat.viterbi(use_trans=False)
        if sc == "transition":
            return lat.transition_walk(self.rng, prev=prev)
        path = lat.viterbi(prev=prev)  # exchangeable: the best first figure, or a stand-in
        if path:
            a, e, j = path[0]
            cands = np.flatnonzero(self._groups[j])
            if len(cands) > 1:
                s = lat.ac[lat._pair(a, e), cands]
                w = np.exp(s - s.max())
                path[0] = (a, e, int(self.rng.choice(cands, p=w / w.sum())))
        return path
