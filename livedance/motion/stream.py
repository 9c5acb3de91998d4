"""Motion generated while the song plays: figure by figure on the beat grid, then frame by frame.

:class:`MotionGenerator` solves a whole choreography at once.  A live engine learns the figures
one at a time (:class:`livedance.learn.online.OnlineChoreographer`) and must emit poses at its
output clock.  Two streaming stages do that:

:class:`MotionStream` — the beat grid (:data:`~livedance.motion.synthesize.FRAMES_PER_BEAT`
frames per beat, model representation) figure by figure, with a fixed lag: a pushed figure's
frames are final at once except its last ``tail_beats`` (default 1), which wait for the next
figure (they bend into it) or :meth:`MotionStream.finish`:

* ``mlpg``: MLPG over a window = the last ``history_beats`` of final frames (pinned to what was
  emitted, so the stream never jumps, and keeping their Δ/Δ² targets, which pull on the frames
  after them) + every frame not yet final.  The banded system couples frames only locally, so
  this is the whole-choreography solve up to ~1e-4 model units (m, rad;
  ``tests/test_motion_stream.py`` asserts < 1e-3);
* ``thesis``: each figure is sampled when pushed and the boundary smoothing of the joint
  generator only reaches a quarter beat into each neighbour, so the stream equals the
  whole-choreography result exactly.

Composition on the floor and the random variation are drawn figure by figure in push order,
as in the joint generator.

:class:`FootPlanter` — the output frames' foot contact, causally: lift to the floor (per figure,
from its final grid frames' lowest foot), support-foot slip removed by moving the root (backward
differences, one-pole smoothing) and a slow pull back inside the floor disc.  ``process`` (whole
signal) and ``process_online`` (blocks) give the same frames.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.signal import lfilter

from livedance.data.corpus import beat_time
from livedance.history import History
from livedance.motion.features import from_model
from livedance.motion.generate import mlpg, smooth_boundaries, thesis_generate
from livedance.motion.synthesize import (
    FOOT_CLEARANCE,
    FRAMES_PER_BEAT,
    ROOT_XZ,
    YAW,
    Motion,
    MotionGenerator,
    Span,
    foot_joints,
    mdl_yaw,
    resample_rows,
    rot_y,
    time_to_beat,
)
from livedance.stream import Stage

__all__ = ["FootPlanter", "MotionStream"]

#: the B-spline's control points around grid frame ``i``: ``i - 1 .. i + 2`` (as a column)
_SPLINE_STEPS = np.arange(-1, 3)[:, None]


class MotionStream(Stage):
    """The beat grid of a choreography, one figure at a time, with a fixed lag.

    Parameters
    ----------
    generator: the :class:`MotionGenerator` whose models, method, variation and seed are used.
    tail_beats: beats at the end of the newest figure held back until the next figure is known
        (the part of a figure its successor bends); the rest is final as soon as it is pushed.
    history_beats: beats of final frames pinned at the start of each MLPG window.

    ``push(label, start_beat, n_beats)`` adds a figure (contiguous with the previous one) and
    returns the grid frames that became final ``(n, D)``; ``finish()`` finalises the rest.
    ``grid_ (G, D)`` holds the final frames kept, from beat ``start_beat_`` (grid frame
    ``g0_ = start_beat_ · FRAMES_PER_BEAT``); ``spans_`` the figures ``(label, first grid
    frame, n)``; ``ready_beat`` the beat up to which the grid is final.  A live engine must
    push each figure at least ``tail_beats`` before the previous one ends.

    Bounded: a reader that will not look back sets :attr:`keep_from` (a beat); the frames
    and figures before it are forgotten as new ones are made (at least the MLPG history and
    the spline's support are kept), so a stream of any length keeps bounded memory.
    """

    def __init__(self, generator: MotionGenerator, tail_beats: float = 1.0,
                 history_beats: float = 1.0):
        self.gen = generator
        self.tail = max(FRAMES_PER_BEAT // 4 + 1, int(round(tail_beats * FRAMES_PER_BEAT)))
        self.history = max(3, int(round(history_beats * FRAMES_PER_BEAT)))
        self.reset()

    def reset(self) -> None:
        """Forget the choreography (the same seed draws the same variation again)."""
        self.rng = np.random.default_rng(self.gen.seed)
        self._state = self.gen.floor_state()
        # pushed figures whose frames are not all final (+ the last final one, for context):
        # (span, composed mean trajectory, deviation (mlpg) or raw sample (thesis))
        self._figs: list[tuple[Span, np.ndarray, np.ndarray | None]] = []
        D = self.gen.skeleton.n_dof
        self._hist_m = np.zeros((0, 3, D))  # mlpg: targets of the last final frames
        self._hist_v = np.zeros((0, 3, D))
        # final grid frames (model representation) and the same as continuous Euler pose
        # frames, indexed from grid frame g0_
        self._grid = History((D,), dtype=np.float64, capacity=4 * FRAMES_PER_BEAT)
        self._euler = History((D,), dtype=np.float64, capacity=4 * FRAMES_PER_BEAT)
        self.spans_: list[tuple[str, int, int]] = []
        self.lifts_: list[float] = []  # FootPlanter.lift_of of each figure's mean trajectory
        self.start_beat_: int | None = None
        self._next_g: int | None = None
        self._finished = False
        self.keep_from: float | None = None
        # what readers in other threads see, replaced whole (never changed in place):
        # (Euler frames kept, index of the first, the figures' first grid frames from g0_,
        # their lifts, their labels)
        self._pub = self._published()

    @property
    def grid_(self) -> np.ndarray:
        """The final grid frames kept ``(G, D)`` (model representation)."""
        return self._grid.view()

    @property
    def euler_(self) -> np.ndarray:
        """:attr:`grid_` as continuous Euler pose frames ``(G, n_dof)``."""
        return self._pub[0]

    def continue_from(self, other: MotionStream) -> None:
        """Start this (empty) stream's first figure where ``other``'s last one left the dancer
        on the floor (position and heading), e.g. a new dance after a change of style."""
        if self._next_g is not None:
            raise ValueError("continue_from() needs a stream without figures")
        self._state["pos"] = np.array(other._state["pos"], dtype=float, copy=True)
        self._state["yaw"] = float(other._state["yaw"])

    def continue_at(self, other: MotionStream, beat: float) -> None:
        """Start this (empty) stream's first figure where ``other`` has the dancer on the
        floor at beat ``beat`` (its root's floor position and heading there): a new dance
        that cuts ``other`` short at that beat."""
        if self._next_g is not None:
            raise ValueError("continue_at() needs a stream without figures")
        a = other.frames(np.array([float(beat)]))[0][0]
        self._state["pos"] = np.array(a[ROOT_XZ], dtype=float)
        self._state["yaw"] = float(a[YAW])

    @property
    def g0_(self) -> int:
        return 0 if self.start_beat_ is None else self.start_beat_ * FRAMES_PER_BEAT

    @property
    def ready_beat(self) -> float:
        """Beat index up to which the grid is final (and readable by :meth:`frames`)."""
        E, e0 = self._pub[:2]
        return (self.g0_ + e0 + len(E)) / FRAMES_PER_BEAT

    @property
    def readable_beat(self) -> float:
        """Beat index up to which :meth:`frames` reads final frames only (the spline needs two
        grid frames beyond the one it reads, except at the end of a finished stream)."""
        E, e0 = self._pub[:2]
        n = e0 + len(E)
        return (self.g0_ + (n if self._finished else max(n - 2, 0))) / FRAMES_PER_BEAT

    @property
    def pushed_beat(self) -> float | None:
        """Beat index where the last pushed figure ends (``None`` before the first)."""
        return None if self._next_g is None else self._next_g / FRAMES_PER_BEAT

    # ------------------------------------------------------------------------------------
    def push(self, label: str, start_beat: int, n_beats: int) -> np.ndarray:
        """Add the next figure; returns the grid frames made final by it."""
        if self._finished:
            raise ValueError("the stream is finished; reset() it first")
        g0 = int(start_beat) * FRAMES_PER_BEAT
        if self._next_g is not None and g0 != self._next_g:
            raise ValueError("figures must be contiguous (each starts where the previous ends)")
        n = int(n_beats) * FRAMES_PER_BEAT
        if n <= 0:
            raise ValueError(f"figure {label} has no beats")
        if self.start_beat_ is None:
            self.start_beat_ = int(start_beat)
        self._next_g = g0 + n
        sp = Span(label, g0, n, self.gen.models.get(label))
        comp = self.gen.compose_one(sp, self._state)
        if self.gen.method == "mlpg":
            extra = self.gen.span_deviation(sp, comp, self.rng) if self.gen.variation > 0 \
                else None
        else:
            extra = self._thesis_raw(sp, comp)
        self._figs.append((sp, comp, extra))
        # new lists, not appends: a reader in another thread sees the old or the new one
        self.spans_ = self.spans_ + [(label, g0, n)]
        self.lifts_ = self.lifts_ + [FootPlanter.lift_of(self.gen.skeleton,
                                                         from_model(comp, self.gen.skeleton))]
        out = self._emit(self._next_g - self.tail)
        self._publish()
        return out

    def finish(self) -> np.ndarray:
        """No more figures: every pushed frame becomes final."""
        if self._next_g is None or self._finished:
            return np.zeros((0, self.gen.skeleton.n_dof))
        self._finished = True
        out = self._emit(self._next_g)
        self._publish()
        return out

    def process_online(self, figures) -> np.ndarray:
        """Push the next figures ``[(label, start_beat, n_beats), …]``; returns the grid
        frames made final by them ``(n, D)`` (``process`` on the whole choreography is the
        grid of the whole-choreography solve)."""
        out = [self.push(*f) for f in figures]
        return np.concatenate(out) if out else np.zeros((0, self.gen.skeleton.n_dof))

    def frames(self, beat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Poses at fractional beat indices ``beat (n,)`` (clipped to the final grid):
        ``angles (n, n_dof)``, root ``lift (n,)`` for :class:`FootPlanter` (the figure's
        :meth:`FootPlanter.lift_of`, ramped from the previous figure's over half a beat) and
        the figure ``labels (n,)``.  A cubic B-spline over the grid's pose frames (continuous
        Euler angles, converted once per final chunk).

        Safe to call from another thread than :meth:`push`: it reads one consistent state
        (published whole by the writer).  Beats before :attr:`keep_from` may be forgotten."""
        E, e0, starts, lifts, names = self._pub  # read once
        G = e0 + len(E)  # grid frames made final (the first e0 forgotten)
        if len(E) == 0:
            raise ValueError("no final grid frames yet")
        gpos = np.minimum(np.maximum(np.asarray(beat, dtype=float) * FRAMES_PER_BEAT - self.g0_,
                                     0), G - 1)
        i = np.minimum(np.floor(gpos).astype(int), G - 1)
        t = (gpos - i)[:, None]
        # the four control points of each frame, (4, n, D), in one gather
        p0, p1, p2, p3 = E[np.maximum(np.minimum(i + _SPLINE_STEPS, G - 1) - e0, 0)]
        # uniform cubic B-spline through the grid's control points: C2 (continuous
        # acceleration, so no jerk spikes at grid frames), smoothing a grid frame by
        # (1, 4, 1) / 6 — 0.2° on a knee bending once per beat at 24 frames per beat
        u = 1.0 - t
        t2, t3 = t ** 2, t ** 3
        angles = (u ** 3 * p0 + (3 * t3 - 6 * t2 + 4) * p1
                  + (-3 * t3 + 3 * t2 + 3 * t + 1) * p2 + t3 * p3) / 6.0
        k = np.minimum(np.maximum(np.searchsorted(starts, gpos, side="right") - 1, 0),
                       len(starts) - 1)
        prev = lifts[np.maximum(k - 1, 0)]
        ramp = np.minimum(np.maximum((gpos - starts[k]) / (FRAMES_PER_BEAT / 2), 0.0), 1.0)
        lift = prev + (lifts[k] - prev) * ramp
        labels = names[k]
        return angles, lift, labels

    # ------------------------------------------------------------------------------------
    def _thesis_raw(self, sp: Span, comp: np.ndarray) -> np.ndarray:
        if sp.model is None:
            return comp
        mdl = sp.model
        yaw = comp[:, YAW] - mdl_yaw(sp, comp)
        x = thesis_generate(mdl.means, mdl.covars, mdl.transmat, sp.n, mdl.mean_traj,
                            oversample=4, variation=self.gen.variation, rng=self.rng)
        dev = x - resample_rows(mdl.mean_traj, sp.n)
        dev[:, [0, 2]] = rot_y(yaw, dev[:, [0, 2]])
        return comp + dev

    def _emit(self, upto: int) -> np.ndarray:
        """Make the grid final up to global grid frame ``upto`` (exclusive)."""
        done = self.g0_ + self._grid.end
        if upto <= done:
            return np.zeros((0, self.gen.skeleton.n_dof))
        if self.gen.method == "thesis":
            out = self._solve_thesis(done, upto)
        else:
            out = self._solve_mlpg(done, upto)
        self._grid.extend(out)
        E = self._euler.view()
        self._euler.extend(from_model(out, self.gen.skeleton, E[-1] if len(E) else None))
        # keep the figures still needed: the last finished one (context) and the unfinished
        finished = [i for i, (sp, _, _) in enumerate(self._figs) if sp.g0 + sp.n <= upto]
        if finished:
            self._figs = self._figs[finished[-1]:]
        return out

    def _publish(self) -> None:
        """Forget what lies before :attr:`keep_from`, then publish the state readers see."""
        if self.keep_from is not None and self.start_beat_ is not None:
            g = self._grid.end if not np.isfinite(self.keep_from) else \
                int(np.floor(self.keep_from * FRAMES_PER_BEAT)) - self.g0_ - 2
            g = min(g, self._grid.end - self.history)  # MLPG pins the last frames
            if g > self._grid.start:
                self._grid.drop_before(g)
                self._euler.drop_before(g)
                # the figures still read: from the one before the first kept frame's on
                first = [j for j, (_, s0, n) in enumerate(self.spans_)
                         if s0 + n > self.g0_ + g]
                cut = max(0, (first[0] if first else len(self.spans_)) - 1)
                if cut:
                    self.spans_, self.lifts_ = self.spans_[cut:], self.lifts_[cut:]
        self._pub = self._published()

    def _published(self) -> tuple:
        """The state :meth:`frames` reads, made once per change (not per read)."""
        spans = self.spans_
        return (self._euler.view(), self._euler.start,
                np.array([g for _, g, _ in spans], dtype=int) - self.g0_,
                np.array(self.lifts_, dtype=float), np.array([lab for lab, _, _ in spans]))

    def release(self) -> None:
        """No frame will be read again: forget all but what another stream's
        :meth:`continue_from` needs (call only when no figure is being pushed)."""
        self.keep_from = np.inf
        self._figs = []  # no figure comes again: their targets are not needed
        self._hist_m, self._hist_v = self._hist_m[:0], self._hist_v[:0]
        self._publish()

    def _solve_thesis(self, done: int, upto: int) -> np.ndarray:
        figs = self._figs
        y = np.concatenate([raw for _, _, raw in figs])
        first = figs[0][0].g0
        bounds = [sp.g0 - first for sp, _, _ in figs[1:]]
        y = smooth_boundaries(y, bounds, FRAMES_PER_BEAT // 4)
        return y[done - first:upto - first]

    def _solve_mlpg(self, done: int, upto: int) -> np.ndarray:
        g = self.gen
        ms, vs = [], []
        for idx, (sp, comp, dev) in enumerate(self._figs):
            end = sp.g0 + sp.n
            if end <= done:
                continue
            last = idx == len(self._figs) - 1
            m, v = g.span_targets(sp, comp, sp.g0 > self.g0_, not (last and self._finished))
            if dev is not None:
                m[:, 0] += dev
            a = max(0, done - sp.g0)
            ms.append(m[a:])
            vs.append(v[a:])
        k = min(self.history, self._grid.end)
        if k:
            # the final frames, pinned (the stream never revises what it emitted), with their
            # own Δ/Δ² targets, which still pull on the frames that follow
            hm, hv = self._hist_m[-k:].copy(), self._hist_v[-k:].copy()
            hm[:, 0] = self.grid_[-k:]
            hv[:, 0] = 1e-10
            ms.insert(0, hm)
            vs.insert(0, hv)
        M, V = np.concatenate(ms), np.concatenate(vs)
        x = mlpg(M, V)
        n = upto - done
        self._hist_m = np.concatenate([self._hist_m, M[k:k + n]])[-self.history:]
        self._hist_v = np.concatenate([self._hist_v, V[k:k + n]])[-self.history:]
        return x[k:k + n]


class FootPlanter(Stage):
    """Causal foot contact for output pose frames (see the module docstring).

    Parameters
    ----------
    skeleton: the skeleton the angles drive.
    fps: output frame rate (Hz).
    contact_margin, contact_speed: a support foot within ``contact_margin`` m of the floor
        clearance and slower than ``contact_speed`` m/s is planted (as :func:`plant_feet`).
    smooth_s: time constant (s) of the one-pole smoothing of the slip correction.
    floor_radius: metres from the centre beyond which the root is pulled back (0 = never),
        with time constant ``tau`` s.

    ``process_online(angles (n, n_dof), lift (n,))`` corrects a block (``lift``: metres to raise the
    root, e.g. :meth:`lift_of` per figure); ``process`` the whole signal; ``reset``.
    """

    def __init__(self, skeleton, fps: float, contact_margin: float = 0.06,
                 contact_speed: float = 2.5, smooth_s: float = 1.0 / 60.0,
                 floor_radius: float = 3.0, tau: float = 4.0):
        self.skeleton, self.fps = skeleton, float(fps)
        self.contact_margin, self.contact_speed = contact_margin, contact_speed
        self.alpha = 1.0 - np.exp(-1.0 / max(smooth_s * self.fps, 1e-9))
        self.floor_radius = floor_radius
        self.beta = 1.0 - np.exp(-1.0 / max(tau * self.fps, 1e-9))
        self.feet = [np.array(j) for j in foot_joints(skeleton).values()]
        if len(self.feet) != 2 or len(self.feet[0]) != len(self.feet[1]):
            raise ValueError("the skeleton needs two feet with the same joints")
        self._fj = tuple(int(j) for j in np.concatenate(self.feet))  # a key of fk_joints' plans
        self.reset()

    def reset(self) -> None:
        self._prev_low: np.ndarray | None = None  # (2, 2) previous lowest-joint xz per foot
        self._corr = np.zeros(2)  # smoothed per-frame correction (m/frame)
        self._offset = np.zeros(2)  # accumulated root xz offset (slip)
        self._pull = np.zeros(2)  # floor pull (m)

    @staticmethod
    def lift_of(skeleton, grid_angles: np.ndarray) -> float:
        """Root lift (m) that puts the 5th-percentile lowest foot joint of ``grid_angles``
        (pose frames of one figure) at the floor clearance."""
        pos = skeleton.fk(grid_angles)
        feet = foot_joints(skeleton)
        low = np.min(np.stack([pos[:, j, 1].min(axis=1) for j in feet.values()], 1), axis=1)
        return float(FOOT_CLEARANCE - np.percentile(low, 5))

    def process_online(self, angles: np.ndarray, lift: np.ndarray) -> np.ndarray:
        """Correct the next block of frames ``angles (n, n_dof)`` with root lifts ``lift (n,)``
        m; returns a corrected copy (``process`` on the whole signal gives the same frames,
        to ~1e-12: the one-pole filter is evaluated in closed form on short blocks)."""
        a = np.array(angles, dtype=float, copy=True)
        n = len(a)
        if n == 0:
            return a
        lift = np.asarray(lift, dtype=float)  # () or (n,): broadcast as a column below
        pos = self.skeleton.fk_joints(a, self._fj).reshape(n, 2, -1, 3)  # the feet only
        rows, sides = _rows(n)
        # each foot's lowest joint (n, 2, 3): the ball of the foot on a pivot, the heel…
        lowest = pos[rows, sides, np.argmin(pos[..., 1], axis=2)]
        low = lowest[..., 1] + lift.reshape(-1, 1)
        # never let the lowest foot sink below half the clearance
        sink = np.maximum(0.0, FOOT_CLEARANCE * 0.5 - np.minimum(low[:, 0], low[:, 1]))
        a[:, 1] += lift + sink
        low = low + sink[:, None]
        lowxz = lowest[..., ::2]  # (n, 2, 2) x, z
        xz = np.empty((n + 1, 2, 2))
        xz[0] = lowxz[0] if self._prev_low is None else self._prev_low
        xz[1:] = lowxz
        vel = xz[1:] - xz[:-1]  # backward difference, m/frame
        self._prev_low = xz[-1].copy()
        v2 = vel * vel
        speed = np.sqrt(v2[..., 0] + v2[..., 1]) * self.fps
        t = rows[:, 0]
        support = np.argmin(low + 0.01 * speed, axis=1)
        planted = (low[t, support] < FOOT_CLEARANCE + self.contact_margin) & \
            (speed[t, support] < self.contact_speed)
        raw = -vel[t, support] * planted[:, None]  # (n, 2)
        # one-pole smoothing and accumulation: vectorised as a recursive filter
        corr, self._corr = _one_pole(raw, self.alpha, self._corr)
        off = self._offset + np.cumsum(corr, axis=0)
        self._offset = off[-1].copy()
        root = a[:, 0:3:2] + off  # the root's x, z
        if self.floor_radius:
            root = self._keep_on_floor(root)
        a[:, 0:3:2] = root
        return a

    def _keep_on_floor(self, root: np.ndarray) -> np.ndarray:
        """Causal slow pull back inside the disc: the overshoot low-passed with ``tau``."""
        r = np.hypot(root[:, 0], root[:, 1])
        out = r > self.floor_radius
        if not out.any() and not self._pull.any():  # inside, never pulled: no pull (zero)
            return root
        # the overshoot of the (already pulled) path is not known before the pull: use the
        # raw path's overshoot, which the pull then follows with a lag of ``tau``
        over = np.where(out, 1.0 - self.floor_radius / np.maximum(r, 1e-9), 0.0)[:, None] * root
        pull, self._pull = _one_pole(over, self.beta, self._pull)
        return root - pull


@functools.lru_cache(maxsize=64)
def _rows(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Index columns ``(n, 1)`` of frames and ``(1, 2)`` of the two feet (made once per block
    size)."""
    rows, sides = np.arange(n)[:, None], np.arange(2)[None, :]
    rows.flags.writeable = sides.flags.writeable = False
    return rows, sides


@functools.lru_cache(maxsize=64)
def _one_pole_powers(n: int, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """The closed form's ``(1 - alpha)`` powers for ``n`` rows (made once per block size: a
    live stream asks for the same few at every block)."""
    g = 1.0 - alpha
    k = np.arange(n)
    pw = g ** np.maximum(k[:, None] - k[None, :], 0) * (k[:, None] >= k[None, :])
    pw.flags.writeable = False
    gk = g ** (k + 1)
    gk.flags.writeable = False
    return pw, gk


def _one_pole(x: np.ndarray, alpha: float, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``y_t = alpha x_t + (1 - alpha) y_{t-1}`` over rows ``x (n, d)`` from ``y_{-1} = state``;
    returns ``(y, y[-1])`` (a closed form for the few frames of a live block, else lfilter)."""
    n = len(x)
    if n <= 16:
        pw, gk = _one_pole_powers(n, alpha)
        y = alpha * (pw @ x) + gk[:, None] * state[None, :]
    else:
        y, _ = lfilter([alpha], [1.0, alpha - 1.0], x, axis=0,
                       zi=((1.0 - alpha) * state)[None, :])
    return y, y[-1].copy()


def streamed_motion(generator: MotionGenerator, figures, beats: np.ndarray,
                    fps: float | None = None, block: int = 0):
    """The streaming motion path run on a whole choreography → :class:`Motion`.

    Figures are pushed one by one into a :class:`MotionStream`; output frames at ``fps``
    (default the generator's) over the choreography's span are read at their beat positions
    (``beats``: the song's beat times, s) and go through a :class:`FootPlanter` (when the
    generator's ``foot_lock`` is on) in blocks of ``block`` frames (0 = one block).  This is
    what a live engine does frame by frame; ``bench/motion.py`` measures it against the joint
    generator.
    """
    fps = float(generator.fps if fps is None else fps)
    beats = np.asarray(beats, dtype=float)
    ms = MotionStream(generator)
    ms.process(figures)
    b0 = ms.start_beat_
    b1 = ms.ready_beat
    t_a, t_b = beat_time(beats, b0), beat_time(beats, b1)
    t = t_a + np.arange(max(1, int(np.floor((t_b - t_a) * fps + 1e-9)))) / fps
    bidx = time_to_beat(beats, t)
    ang, lift, labels = ms.frames(bidx)
    if generator.foot_lock:
        fp = FootPlanter(generator.skeleton, fps,
                         floor_radius=2.0 * generator.floor_radius if generator.floor_radius
                         else 0.0)
        n = len(ang) if block <= 0 else block
        ang = np.concatenate([fp.process_online(ang[i:i + n], lift[i:i + n])
                              for i in range(0, len(ang), n)])
    inner = [beat_time(beats, g / FRAMES_PER_BEAT) for _, g, _ in ms.spans_[1:]]
    return Motion(ang, fps, t_a, labels, bidx, np.array(inner),
                  {"method": generator.method, "variation": generator.variation,
                   "seed": generator.seed, "streamed": True})
