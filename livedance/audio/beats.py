"""Beat, tempo and bar-line tracking: a bar-pointer state space, online and offline.

The model (after Krebs, Böck & Widmer 2015, "An efficient state-space model for joint tempo and
meter tracking") is a hidden Markov model whose state is *(meter, beat in bar, tempo, position
in beat)*: meters 3 and 4; tempo is a beat interval of ``N`` frames (log-spaced integers between
``min_bpm`` and ``max_bpm``); the position advances one frame per frame, and only when it wraps
onto the next beat may the tempo change (probability ``exp(-lambda |N/N' - 1|)``, plus a small
floor so that a sudden tempo step can be followed) and, at a bar line, the meter
(``meter_change``).  Observations (``activation``):

* by default (``activation="default"``) the learned, strictly causal per-frame
  ``(P(beat), P(downbeat))`` of :class:`~livedance.audio.activation.BeatActivation` (shipped
  weights), used as madmom's DBN does: on the first ``1/obs_lambda`` of a beat a beat state
  has likelihood ``P(beat)``, a downbeat state ``P(downbeat)``, every other state
  ``(1 - P(beat) - P(downbeat)) / (obs_lambda - 1)``; times the Gamma harmonic-change factor
  below (``harm_gain``); online also a delayed bar-line factor (``bar_activation``): 0.5 s
  after each frame a second small network, having heard that 0.5 s, says whether the frame
  was a bar line, and the states a bar line passed 0.5 s ago are weighted by it;
* with ``activation=None``, the hand-made onset cues of
  :class:`~livedance.audio.onset.OnsetFeatures`: on the first ``1/obs_lambda`` of a beat the
  broadband and the low-band flux are expected high, on a downbeat the low-band flux (kick,
  bass) higher still, and ``harm_window - 1`` frames after a bar line the harmonic-change cue
  (chords change on bar lines).  Each cue, normalised by its running mean, has a Gamma density
  per state class (:class:`ObservationModel`; measured on ChoreoNet and tutorial music, not on
  GTZAN), so that no hypothesis is rewarded merely for having more beats or bars.

:class:`OnlineBeatTracker` filters the state forward (strictly causal) and reports after every
block the beats so far, the predicted next beat and downbeat, tempo, position in bar, meter and
a confidence.  A beat is emitted when the circular mean of the beat phase over the predicted
posterior wraps (a smoother cue than the arg-max state), labelled by the most probable
(meter, beat in bar).  :class:`OfflineBeatTracker` decodes the whole file with Viterbi.
Everything is vectorised over the states; transitions are a shift plus a small
``tempi x tempi`` matrix at beat boundaries, so the cost per frame is ``O(states)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.signal import lfilter
from scipy.special import gammaln

from livedance.audio.activation import BeatActivation, default_weights_path
from livedance.audio.onset import ANALYSIS_SR, OnsetFeatures

__all__ = [
    "BarStateSpace",
    "BeatEvent",
    "BeatReport",
    "BeatResult",
    "ObservationModel",
    "OfflineBeatTracker",
    "OnlineBeatTracker",
]


# --------------------------------------------------------------------------- state space
class BarStateSpace:
    """States of the bar pointer, laid out so that positions of one (meter, beat, tempo) are
    contiguous.

    Attributes (all ``(n_states,)`` unless stated): ``meter``, ``beat`` (0-based beat in bar),
    ``tempo`` (index into ``intervals``), ``pos`` (frames since the beat), ``since_bar``
    (frames since the bar line); ``intervals`` ``(n_tempi,)`` beat intervals in frames;
    ``first[m]``/``last[m]`` ``(m, n_tempi)`` state indices of position 0 / last position of
    each beat of meter ``m``.
    """

    def __init__(self, fps: float, min_bpm: float, max_bpm: float, n_tempi: int | None,
                 meters: tuple[int, ...] = (3, 4)):
        lo = int(np.ceil(60.0 * fps / max_bpm))
        hi = int(np.floor(60.0 * fps / min_bpm))
        iv = np.arange(lo, hi + 1)
        if n_tempi is not None and n_tempi < len(iv):
            iv = np.unique(np.round(np.geomspace(lo, hi, n_tempi)).astype(int))
        self.fps = fps
        self.intervals = iv
        self.meters = tuple(meters)
        K = len(iv)
        meter, beat, tempo, pos, since = [], [], [], [], []
        self.first: dict[int, np.ndarray] = {}
        self.last: dict[int, np.ndarray] = {}
        off = 0
        for m in self.meters:
            first = np.zeros((m, K), dtype=np.int64)
            last = np.zeros((m, K), dtype=np.int64)
            for b in range(m):
                for k, n in enumerate(iv):
                    first[b, k] = off
                    last[b, k] = off + n - 1
                    meter.append(np.full(n, m))
                    beat.append(np.full(n, b))
                    tempo.append(np.full(n, k))
                    pos.append(np.arange(n))
                    since.append(b * n + np.arange(n))
                    off += n
            self.first[m] = first
            self.last[m] = last
        self.meter = np.concatenate(meter)
        self.beat = np.concatenate(beat)
        self.tempo = np.concatenate(tempo)
        self.pos = np.concatenate(pos)
        self.since_bar = np.concatenate(since)
        self.n_states = off
        self.nonfirst = np.nonzero(self.pos > 0)[0]
        self.interval_of_state = iv[self.tempo]

    def bpm(self, tempo_index) -> np.ndarray:
        return 60.0 * self.fps / self.intervals[tempo_index]


def tempo_transition(intervals: np.ndarray, lam: float, floor: float) -> np.ndarray:
    """Row-stochastic ``(K, K)`` tempo change matrix at a beat boundary."""
    ratio = intervals[None, :] / intervals[:, None]
    T = np.exp(-lam * np.abs(ratio - 1.0))
    T /= T.sum(axis=1, keepdims=True)
    T = (1.0 - floor) * T + floor / len(intervals)
    return T


# --------------------------------------------------------------------------- observations
def gamma_log_ratio(u: np.ndarray, k1: float, th1: float, k0: float, th0: float,
                    eps: float = 0.01) -> np.ndarray:
    """``log Gamma(u; k1, th1) - log Gamma(u; k0, th0)`` for ``u >= 0`` (clipped at ``eps``)."""
    u = np.maximum(u, eps)
    return ((k1 - k0) * np.log(u) - u / th1 + u / th0 - gammaln(k1) + gammaln(k0)
            - k1 * np.log(th1) + k0 * np.log(th0))


class ObservationModel:
    """Per-frame likelihoods of the three onset cues for every state.

    Each cue is normalised causally, ``u = log(1 + x / (mean + floor))`` with ``mean`` its
    exponential running mean over ``norm_seconds`` before the frame, and modelled by a Gamma
    density per state class; the state likelihood is the density ratio raised to ``weight``
    (< 1 because neighbouring frames are not independent).  The densities ``GAMMA`` (shape,
    scale) were measured with this front end on the ChoreoNet ballroom music and the three
    tutorial clips (never on GTZAN): broadband flux on non-beat / beat frames, low-band flux on
    non-beat frames / other beats / downbeats, harmonic change elsewhere / ``harm_lag`` frames
    after a bar line.  Classes of one cue share the scale (pooled), so that the ratio grows
    monotonically with the cue (``u^(k1-k0)``); only the shapes differ.
    Proper densities matter: a ratio that is never below 1 would reward any hypothesis with
    more beats or bars (double tempo, meter 3).
    """

    GAMMA = {
        "flux": ((1.4, 0.32), (4.5, 0.32)),  # non-beat, beat
        "low": ((0.6, 0.62), (1.5, 0.62), (2.45, 0.62)),  # non-beat, other beat, downbeat
        "harm": ((3.05, 0.18), (4.5, 0.18)),  # elsewhere, harm_lag frames after a bar line
    }

    def __init__(self, space: BarStateSpace, fps: float, obs_lambda: float = 16.0,
                 beat_gain: float = 0.5, down_gain: float = 0.5, harm_gain: float = 0.5,
                 low_gain: float = 1.0, harm_lag: int = 12, norm_seconds: float = 3.0,
                 floors: tuple[float, float, float] = (0.5, 0.1, 0.02),
                 min_width: int = 1, round_up: bool = False):
        self.space = space
        self.beat_gain = beat_gain
        self.down_gain = down_gain
        self.harm_gain = harm_gain
        self.low_gain = low_gain
        # the first 1/obs_lambda of a beat (rounded, or with ``round_up`` rounded up past a
        # quarter frame), at least ``min_width`` frames, are "beat" frames
        w = space.interval_of_state / obs_lambda
        w = np.ceil(w - 0.25) if round_up else np.round(w)
        width = np.maximum(max(1, int(min_width)), w).astype(int)
        is_beat = space.pos < width
        self.cls = np.where(is_beat, np.where(space.beat == 0, 2, 1), 0).astype(np.int64)
        self.harm_idx = np.nonzero(space.since_bar == harm_lag)[0]
        self.beat_idx = np.nonzero(self.cls == 1)[0]
        self.down_idx = np.nonzero(self.cls == 2)[0]
        self.alpha = 1.0 / max(1.0, norm_seconds * fps)
        self.floors = np.asarray(floors, dtype=np.float64)
        g = self.GAMMA
        pairs = [(g["flux"][1], g["flux"][0]), (g["low"][1], g["low"][0]),
                 (g["low"][2], g["low"][1]), (g["harm"][1], g["harm"][0])]
        rows = [(a[0], a[1], b[0], b[1]) for a, b in pairs]
        self._gp = tuple(np.array(v) for v in zip(*rows, strict=True))
        k1, th1, k0, th0 = self._gp
        # the terms of gamma_log_ratio that do not depend on u, evaluated once
        self._gconst = (k1 - k0, th1, th0, gammaln(k1), gammaln(k0), k1 * np.log(th1),
                        k0 * np.log(th0))
        self._cols = np.array([0, 1, 1, 2])  # the cue of each ratio
        self.reset()

    def reset(self) -> None:
        self._mean: np.ndarray | None = None

    def normalise(self, F: np.ndarray) -> np.ndarray:
        """Causal running normalisation of cues ``(n, 3)`` → ``z`` ``(n, 3)`` (streaming).

        Each frame is divided by the exponential mean of the frames *before* it plus a floor.
        """
        F = np.asarray(F, dtype=np.float64)
        if len(F) == 0:
            return F.copy()
        a = self.alpha
        m0 = np.zeros(F.shape[1]) if self._mean is None else self._mean
        if len(F) <= 4:  # the common online case: a plain recursion (on floats) is cheaper
            fl = self.floors.tolist()
            m = m0.tolist()
            b = 1.0 - a
            z = []
            for row in F.tolist():
                z.append([x / (mc + f) for x, mc, f in zip(row, m, fl, strict=True)])
                m = [b * mc + a * x for x, mc in zip(row, m, strict=True)]
            self._mean = np.array(m)
            return np.array(z)
        y = lfilter([a], [1.0, -(1.0 - a)], F, axis=0, zi=((1.0 - a) * m0)[None, :])[0]
        before = np.vstack([m0[None, :], y[:-1]])
        self._mean = y[-1].copy()
        return F / (before + self.floors[None, :])

    def likelihoods(self, z: np.ndarray) -> np.ndarray:
        """Per frame: likelihood of a non-beat, beat, downbeat state and the harmonic factor
        → ``(n, 4)`` (relative to a non-beat state)."""
        u = np.maximum(np.log1p(z[:, self._cols]), 0.01)
        dk, th1, th0, g1, g0, l1, l0 = self._gconst
        # = gamma_log_ratio(u, *self._gp), the same arithmetic in the same order
        r = dk * np.log(u) - u / th1 + u / th0 - g1 + g0 - l1 + l0  # (n, 4)
        out = np.zeros((len(z), 4))
        out[:, 1] = self.beat_gain * (r[:, 0] + self.low_gain * r[:, 1])
        out[:, 2] = out[:, 1] + self.down_gain * r[:, 2]
        out[:, 3] = self.harm_gain * r[:, 3]
        np.minimum(np.maximum(out, -50.0, out=out), 50.0, out=out)  # clipped to ±50
        return np.exp(out, out=out)

    def frame(self, lk: np.ndarray) -> np.ndarray:
        """State likelihood ``(n_states,)`` from one row of :meth:`likelihoods`."""
        L = lk[:3][self.cls]
        L[self.harm_idx] *= lk[3]
        return L

    def apply(self, a: np.ndarray, lk: np.ndarray) -> None:
        """Multiply ``a`` in place by the likelihoods of one frame (same as ``a *= frame(lk)``,
        touching only the few beat and harmonic states: non-beat states have likelihood 1)."""
        a[self.beat_idx] *= lk[1]
        a[self.down_idx] *= lk[2]
        a[self.harm_idx] *= lk[3]


# --------------------------------------------------------------------------- results
@dataclass
class BeatEvent:
    """A beat found online: ``time`` (s), ``beat_in_bar`` (1 = downbeat), ``bpm``, ``meter``."""

    time: float
    beat_in_bar: int
    bpm: float
    meter: int


@dataclass
class BeatReport:
    """The online tracker's view after a block.

    ``time``: stream time (s) up to which audio has been analysed; ``beats``/``beat_in_bar``:
    all beats so far; ``next_beat``/``next_downbeat``: predicted times (s, ``nan`` before lock);
    ``bpm``; ``position``: current position in the bar in beats (0 ≤ position < meter, 0 = on
    the downbeat); ``meter``; ``confidence`` in [0, 1]; ``active``: music is playing.
    """

    time: float = 0.0
    beats: np.ndarray = field(default_factory=lambda: np.zeros(0))
    beat_in_bar: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    next_beat: float = float("nan")
    next_downbeat: float = float("nan")
    bpm: float = float("nan")
    position: float = float("nan")
    meter: int = 4
    confidence: float = 0.0
    active: bool = False


@dataclass
class BeatResult:
    """Whole-signal tracking: ``beats`` (s), ``beat_in_bar`` (1 = downbeat), per-beat ``bpm``,
    ``meter`` (most frequent), ``onset`` cues ``(n, 3)`` at ``fps``."""

    beats: np.ndarray
    beat_in_bar: np.ndarray
    bpm: np.ndarray
    meter: int
    onset: np.ndarray
    fps: float

    @property
    def downbeats(self) -> np.ndarray:
        return self.beats[self.beat_in_bar == 1]

    @property
    def tempo(self) -> float:
        """Median tempo in BPM (``nan`` without beats)."""
        if len(self.beats) < 2:
            return float("nan")
        return float(60.0 / np.median(np.diff(self.beats)))


# --------------------------------------------------------------------------- trackers
class _BarPointer:
    """Shared hyper-parameters, state space and observation model.

    ``activation``: ``"default"`` (the shipped learned activation), a
    :class:`~livedance.audio.activation.BeatActivation` or the path of its ``.npz``, or
    ``None`` for the hand-made Gamma cues.  With the learned activation: ``act_gain`` and
    ``down_act_gain`` weight its beat-or-not and downbeat-or-beat ratios; beat regions are the
    first ``interval / obs_lambda`` frames rounded up past a quarter frame (at least
    ``beat_frames``); online, a beat is only emitted if the activation reached
    ``beat_evidence`` since the previous one (no beats extrapolated into silence after the
    music).  ``bar_activation`` (``"auto"``: the shipped one online, none offline; or a
    causal :class:`~livedance.audio.activation.BeatActivation` with a ``target_delay`` ``D``,
    or its path, or ``None``) is the delayed bar-line evidence: at frame ``t`` it judges
    frame ``t - D`` having heard ``D`` frames past it, and the states a bar line passed ``D``
    frames ago are weighted by ``(q / pi) ** bar_gain``, ``q`` its downbeat share of the beat
    mass and ``pi`` the prior share (``bar_prior``, default ``1 / meter``).
    ``offset`` (s, added to beat times), ``transition_lambda``, ``tempo_floor``,
    ``tempo_prior`` (strength of a log-normal preference for tempi near 120 BPM at every
    beat), ``harm_gain``, ``down_act_gain`` default per tracker and front end (``_LEARNED``,
    ``_CUES``; measured with bench/beats.py, the learned ones cross-validated by piece).
    """

    # defaults with the learned activation, per tracker (measured with bench/beats.py on
    # GTZAN and ChoreoNet, cross-validated by piece); the hand-made cues: _CUES
    _LEARNED = {"transition_lambda": 70.0, "tempo_floor": 1e-5, "harm_gain": 2.0,
                "tempo_prior": 0.0, "down_act_gain": 0.5, "offset": 0.0,
                "bar_activation": "default"}
    _CUES = {"transition_lambda": 30.0, "tempo_floor": 1e-3, "harm_gain": 2.0,
             "tempo_prior": 0.0, "down_act_gain": 1.0, "offset": 0.02, "bar_activation": None}

    def __init__(self, sr: int = ANALYSIS_SR, fps: float = 50.0, min_bpm: float = 55.0,
                 max_bpm: float = 215.0, n_tempi: int | None = 48, meters: tuple[int, ...] = (3, 4),
                 transition_lambda: float | None = None, tempo_floor: float | None = None,
                 meter_change: float = 1e-6, obs_lambda: float = 16.0, beat_gain: float = 1.0,
                 down_gain: float = 0.5, harm_gain: float | None = None, harm_window: int = 20,
                 norm_seconds: float = 3.0, tempo_prior: float | None = None,
                 activity_threshold: float = 0.5, offset: float | None = None,
                 low_gain: float = 1.0,
                 activation: BeatActivation | str | Path | None = "default",
                 act_gain: float = 1.0, down_act_gain: float | None = None,
                 beat_frames: int | None = None, beat_evidence: float = 0.1,
                 bar_activation: BeatActivation | str | Path | None = "auto",
                 bar_gain: float = 2.0, bar_prior: float | None = None):
        self.sr = sr
        self.fps = fps
        self.min_bpm = min_bpm
        self.max_bpm = max_bpm
        self.n_tempi = n_tempi
        self.meters = tuple(meters)
        self.transition_lambda = transition_lambda
        self.tempo_floor = tempo_floor
        self.meter_change = meter_change
        self.obs_lambda = obs_lambda
        self.beat_gain = beat_gain
        self.down_gain = down_gain
        self.harm_gain = harm_gain
        self.harm_window = harm_window
        self.norm_seconds = norm_seconds
        self.tempo_prior = tempo_prior
        self.activity_threshold = activity_threshold
        self.offset = offset
        self.low_gain = low_gain
        self.activation = activation
        self.act_gain = act_gain
        self.down_act_gain = down_act_gain
        if activation is None:
            self.act_ = None
        elif isinstance(activation, BeatActivation):
            self.act_ = activation
        else:
            self.act_ = BeatActivation.load(self._default_weights() if activation == "default"
                                            else activation)
        self.bar_activation = bar_activation
        dflt = self._LEARNED if self.act_ is not None else self._CUES

        def pick(name, value):
            return dflt[name] if value is None else value

        if bar_activation == "auto":
            bar_activation = dflt["bar_activation"]
        self.tempo_floor_ = float(pick("tempo_floor", tempo_floor))
        self.down_act_gain_ = float(pick("down_act_gain", down_act_gain))
        self.bar_gain = bar_gain
        self.bar_prior = bar_prior
        if bar_activation is None or self.act_ is None:
            self.bact_ = None
        elif isinstance(bar_activation, BeatActivation):
            self.bact_ = bar_activation
        else:
            self.bact_ = BeatActivation.load(default_weights_path(bar=True)
                                             if bar_activation == "default" else bar_activation)
        self.onset = OnsetFeatures(sr, fps=fps, harm_window=harm_window,
                                   bands=self.act_ is not None)
        self.fps_ = self.onset.fps
        if self.act_ is not None and (self.act_.n_bands_ != self.onset.n_bands
                                      or abs(self.act_.fps_ - self.fps_) > 1e-6):
            raise ValueError(f"beat activation expects {self.act_.n_bands_} bands at "
                             f"{self.act_.fps_:g} fps, the front end gives "
                             f"{self.onset.n_bands} at {self.fps_:g}")
        self.space_ = BarStateSpace(self.fps_, min_bpm, max_bpm, n_tempi, self.meters)
        if self.bact_ is not None:
            D = self.bact_.target_delay
            if not self.bact_.causal or not 0 < D < min(self.meters) * self.space_.intervals[0]:
                raise ValueError("the bar activation must be causal with 0 < target_delay < "
                                 "the shortest bar")
            if self.bact_.n_bands_ != self.act_.n_bands_:
                raise ValueError("the bar activation expects other onset frames")
            # the same base features as the beat activation: computed once, by it
            self._bar_shared = self.bact_.shares_base(self.act_)
            if self._bar_shared:
                self.act_.keep_history(max(self.bact_.lags))
            # per meter: the states a bar line passed exactly ``target_delay`` frames ago,
            # and the prior share of downbeats among beats (1 / meter)
            sp = self.space_
            bar = sp.since_bar == D
            self.bar_idx_ = [np.nonzero(bar & (sp.meter == m))[0] for m in self.meters]
            self.bar_pi_ = [1.0 / m if bar_prior is None else float(bar_prior)
                            for m in self.meters]
        self.beat_frames = beat_frames
        self.beat_evidence = beat_evidence
        self.beat_frames_ = 1 if beat_frames is None else int(beat_frames)
        harm_gain = pick("harm_gain", harm_gain)
        self.harm_gain_ = float(harm_gain)
        self.obs_ = ObservationModel(self.space_, self.fps_, obs_lambda, beat_gain, down_gain,
                                     harm_gain, low_gain, harm_window - 1, norm_seconds,
                                     min_width=self.beat_frames_,
                                     round_up=self.act_ is not None)
        self.transition_lambda_ = float(pick("transition_lambda", transition_lambda))
        self.offset_ = float(pick("offset", offset))
        T = tempo_transition(self.space_.intervals, self.transition_lambda_, self.tempo_floor_)
        self.tempo_prior_ = float(pick("tempo_prior", tempo_prior))
        if self.tempo_prior_ > 0:
            # log-normal preference for tempi near 120 BPM, applied at every beat
            bpm = self.space_.bpm(np.arange(len(self.space_.intervals)))
            w = np.exp(-0.5 * self.tempo_prior_ * np.log2(bpm / 120.0) ** 2)
            T = T * w[None, :]
        self.T_ = T
        sp = self.space_
        init = 1.0 / sp.interval_of_state  # uniform over tempo and phase
        self.init_ = init / init.sum()
        self._build_transitions()
        self._groups = [(m, b) for m in self.meters for b in range(m)]
        gidx = {g: i for i, g in enumerate(self._groups)}
        self._group = np.array([gidx[(int(m), int(b))]
                                for m, b in zip(sp.meter, sp.beat, strict=True)])
        self._n_groups = len(self._groups)
        phi = 2 * np.pi * sp.pos / sp.interval_of_state
        self._cphi, self._sphi = np.cos(phi), np.sin(phi)
        self._sincos = np.stack([self._sphi, self._cphi])  # (2, n_states)
        # every (meter, beat) block of states has the same (tempo, position) layout, so the
        # phase sums are one small product of the (blocks, L) posterior with (2, L) sin/cos
        self.n_blocks_ = nb = sum(self.meters)
        self._block = sp.n_states // nb
        assert self._block * nb == sp.n_states
        self._sincos_block = np.ascontiguousarray(  # rows sin, cos, 1 (the mass)
            np.vstack([self._sincos[:, :self._block], np.ones(self._block)]))
        self._early = np.nonzero(sp.pos < sp.interval_of_state / 2)[0]
        self._interval_list = sp.interval_of_state.tolist()  # per state, as Python ints

    @staticmethod
    def _default_weights() -> Path:
        return default_weights_path()

    def _likelihoods(self, F: np.ndarray, whole: bool = False) -> np.ndarray:
        """Observation ratios ``(n, 4)`` (non-beat, beat, downbeat, harmonic factor; relative
        to a non-beat state) of new onset frames (streaming: call in stream order).

        With the learned activation ``(p_b, p_d)`` (madmom's DBN observation): a beat state
        ``p_b``, a downbeat state ``p_d``, a non-beat state ``(1 - p_b - p_d) / (lambda - 1)``,
        with the beat-or-not ratio ``(p_b + p_d) / p_non`` raised to ``act_gain`` and the
        which-beat share ``p_b / (p_b + p_d)`` (or ``p_d / ...``) to ``down_act_gain``; times
        the Gamma harmonic-change factor (on the activation's normalised harmonic cue) if
        ``harm_gain > 0``.  Without it: the Gamma cues of :class:`ObservationModel`."""
        if self.act_ is None:
            return self.obs_.likelihoods(self.obs_.normalise(F))
        act = self.act_
        if whole:
            P = act.predict(F).astype(np.float64)
        else:
            P = act.process_online(F).astype(np.float64)
        u = act.last_cues_  # the normalised cues of these frames
        self._act_sum = P[:, 0] + P[:, 1]
        P = np.maximum(P, 1e-6)
        pbd = P[:, 0] + P[:, 1]
        pn = np.maximum(1.0 - pbd, 1e-4) / (self.obs_lambda - 1.0)
        out = np.empty((len(F), 4))
        out[:, 0] = 1.0
        r = np.log(P / pbd[:, None])  # which kind of beat
        r *= self.down_act_gain_
        r += (self.act_gain * np.log(pbd / pn))[:, None]  # a beat or not
        np.exp(np.minimum(r, 50.0), out=out[:, 1:3])
        if self.harm_gain_ > 0:
            # the Gamma harmonic-change ratio of ObservationModel, on the activation's
            # normalised harmonic cue (its running mean is over context_seconds)
            h = np.maximum(u[:, 2].astype(np.float64), 0.01)
            dk, th1, th0, g1, g0, l1, l0 = (v[3] for v in self.obs_._gconst)
            r = dk * np.log(h) - h / th1 + h / th0 - g1 + g0 - l1 + l0
            r *= self.harm_gain_
            np.exp(np.clip(r, -50.0, 50.0), out=out[:, 3])
        else:
            out[:, 3] = 1.0
        return out

    @property
    def _harm_const(self) -> tuple[float, float, float, float]:
        """(k1 - k0, theta1, theta0, constant) of the harmonic-change Gamma ratio."""
        c = getattr(self, "_harm_const_", None)
        if c is None:
            dk, th1, th0, g1, g0, l1, l0 = (float(v[3]) for v in self.obs_._gconst)
            c = self._harm_const_ = (dk, th1, th0, -g1 + g0 - l1 + l0)
        return c

    def _likelihood_rows(self, F: np.ndarray) -> list[list[float]]:
        """:meth:`_likelihoods` of the learned activation computed row by row on Python floats
        (the online path: the same arithmetic whatever the block size, and cheaper than
        numpy on the one or two frames a block brings)."""
        if len(F) > 4096 and self.bact_ is not None and self._bar_shared:
            # the shared base features are kept for one chunk of frames at a time
            rows, sums = [], []
            for s in range(0, len(F), 4096):
                rows += self._likelihood_rows(F[s:s + 4096])
                sums += self._act_sum
            self._act_sum = sums
            return rows
        act = self.act_
        P = act.process_rows(F)
        harm = act.last_cues_[:, 2].tolist()
        g, dg, hg = self.act_gain, self.down_act_gain_, self.harm_gain_
        inv = 1.0 / (self.obs_lambda - 1.0)
        dk, th1, th0, hc = self._harm_const
        log, exp = math.log, math.exp
        rows = []
        for (pb, pd), h in zip(P, harm, strict=True):
            pb = max(pb, 1e-6)
            pd = max(pd, 1e-6)
            pbd = pb + pd
            beat = g * log(pbd / (max(1.0 - pbd, 1e-4) * inv))
            lb = exp(min(dg * log(pb / pbd) + beat, 50.0))
            ld = exp(min(dg * log(pd / pbd) + beat, 50.0))
            if hg > 0:
                h = max(h, 0.01)
                r = hg * (dk * log(h) - h / th1 + h / th0 + hc)
                lh = exp(min(max(r, -50.0), 50.0))
            else:
                lh = 1.0
            rows.append([1.0, lb, ld, lh])
        self._act_sum = [pb + pd for pb, pd in P]
        if self.bact_ is not None:
            # the delayed bar-line evidence: did a bar start target_delay frames ago?
            # (q: its downbeat share of the beat mass, pulled to the prior when no beat)
            bg = self.bar_gain
            Q = (self.bact_.process_rows_from(act, len(F)) if self._bar_shared
                 else self.bact_.process_rows(F))
            for row, (qb, qd) in zip(rows, Q, strict=True):
                for pi in self.bar_pi_:
                    q = (qd + 0.05 * pi) / (qb + qd + 0.05)
                    row.append(exp(min(max(bg * log(q / pi), -50.0), 50.0)))
        return rows

    def _bar_factors(self, F: np.ndarray) -> np.ndarray:
        """Whole-signal factors ``(n, n_meters)`` of the states a bar line passed
        ``target_delay`` frames ago (the arithmetic of :meth:`_likelihood_rows`)."""
        Q = self.bact_.predict(F).astype(np.float64)
        out = np.empty((len(Q), len(self.bar_idx_)))
        for j, pi in enumerate(self.bar_pi_):
            q = (Q[:, 1] + 0.05 * pi) / (Q[:, 0] + Q[:, 1] + 0.05)
            out[:, j] = np.exp(np.clip(self.bar_gain * np.log(q / pi), -50.0, 50.0))
        return out

    def _reset_observations(self) -> None:
        self.onset.reset()
        self.obs_.reset()
        if self.act_ is not None:
            self.act_.reset()
        if self.bact_ is not None:
            self.bact_.reset()

    def _build_transitions(self) -> None:
        """Stack the first/last states of every beat of every meter, ``(n_beats_total, K)``,
        and the beat-to-beat source matrix ``M`` (beat b-1 feeds beat b; at a bar line a
        fraction ``meter_change`` comes from the other meters' last beats)."""
        sp = self.space_
        self.first_all_ = np.concatenate([sp.first[m] for m in self.meters])
        self.last_all_ = np.concatenate([sp.last[m] for m in self.meters])
        nb = len(self.first_all_)
        M = np.zeros((nb, nb))
        src = np.zeros(nb, dtype=np.int64)
        row = 0
        bar_ends = []
        for m in self.meters:
            bar_ends.append(row + m - 1)
            row += m
        row = 0
        for mi, m in enumerate(self.meters):
            for b in range(m):
                r = row + b
                if b > 0:
                    M[r, r - 1] = 1.0
                    src[r] = r - 1
                else:
                    own = bar_ends[mi]
                    src[r] = own
                    others = [e for j, e in enumerate(bar_ends) if j != mi]
                    eps = self.meter_change if others else 0.0
                    M[r, own] = 1.0 - eps
                    for e in others:
                        M[r, e] = eps / len(others)
            row += m
        self.M_ = M
        self.src_ = src  # Viterbi: no meter change within a piece

    def _forward_step(self, a: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """One prediction step of the forward filter (sum-product), into ``out`` if given.

        States are laid out beat by beat with position 0 first, so the advance by one
        position is a shift by one; every first state is then overwritten by the beat
        boundary transition."""
        new = np.empty_like(a) if out is None else out
        new[1:] = a[:-1]
        new[self.first_all_] = self.M_ @ a[self.last_all_] @ self.T_
        return new

    def _viterbi_step(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One max-product step; returns the new vector and the arg-max source tempo of every
        first state ``(n_beats_total, K)``."""
        new = np.empty_like(d)
        new[self.space_.nonfirst] = d[self.space_.nonfirst - 1]
        lasts = d[self.last_all_][self.src_]  # (nb, K_from)
        cand = lasts[:, :, None] * self.T_[None, :, :]
        arg = cand.argmax(axis=1)
        new[self.first_all_] = np.take_along_axis(cand, arg[:, None, :], axis=1)[:, 0, :]
        return new, arg


class OnlineBeatTracker(_BarPointer):
    """Causal beat, downbeat, tempo and meter tracker (forward filtering of the bar pointer).

    Feed blocks with :meth:`process_online` (any size, at ``sr``); each call returns the new
    :class:`BeatEvent` s, and :attr:`report` gives the current :class:`BeatReport`.
    :meth:`process` runs a whole signal through the same path (identical beats whatever the
    block size); :meth:`result` returns what was tracked so far.  A beat is reported at the
    frame where the circular mean of the beat phase over the predicted posterior wraps,
    at least 0.6 beat after the previous one, while music is playing (the 1 s mean of the flux
    above ``activity_threshold``).  ``report.confidence`` is the concentration of the beat phase
    (resultant length in [0, 1], averaged over ~2 s): ~0.4 on white noise, > 0.9 on clear beats.
    """

    def __init__(self, sr: int = ANALYSIS_SR, **kwargs):
        super().__init__(sr, **kwargs)
        if self.act_ is not None and not self.act_.causal:
            raise ValueError("the online tracker needs a causal activation (no negative lags)")
        self.reset()

    def reset(self) -> None:
        """Start a new stream."""
        self._reset_observations()
        self._a = self.init_.copy()
        self._spare = np.empty_like(self._a)  # the next posterior is written here
        self._frame = 0
        self._beats: list[float] = []
        self._bib: list[int] = []
        self._meters: list[int] = []
        self._last_beat_frame = -10**9
        self._evidence = 0.0  # learned activation: its maximum since the last beat
        self._prev_pos = 0.0
        self._activity = 0.0
        self._conf = 0.0
        self._onsets: list[np.ndarray] = []
        self._started = False  # a frame has been filtered
        self._active = False
        self._act_sum = []  # the activation of the last frames fed (last_activation)

    def process_online(self, block: np.ndarray, last: bool = False) -> list[BeatEvent]:
        """Feed a block of samples (mono, at ``sr``); return the beats found in it."""
        return self.process_frames(self.onset.process_online(block, last=last))

    def process_frames(self, F: np.ndarray) -> list[BeatEvent]:
        """Feed the next onset frames ``(k, n_features)`` of :attr:`onset` (what
        :meth:`process_online` does after the front end); return the beats found."""
        events: list[BeatEvent] = []
        if len(F) == 0:
            self._act_sum = []
            return events
        learned = self.act_ is not None
        if learned:
            lk = self._likelihood_rows(F)
            acts = self._act_sum
        else:
            lk = self._likelihoods(F).tolist()
        ev_min = self.beat_evidence
        F = F[:, :3]
        self._onsets.append(F)
        flux = F[:, 0].tolist()
        a = 1.0 / self.fps_
        obs, sincos = self.obs_, self._sincos_block
        nb, L = self.n_blocks_, self._block
        beat_idx, down_idx, harm_idx = obs.beat_idx, obs.down_idx, obs.harm_idx
        bar_idx = self.bar_idx_ if self.bact_ is not None else None
        conf_len = 2.0 * self.fps_
        two_pi = 2 * np.pi
        for i in range(len(F)):
            self._activity += a * (flux[i] - self._activity)
            new = self._forward_step(self._a, out=self._spare)
            # beat phase: circular mean of position / interval over the predicted posterior
            # (before this frame's evidence: a steadier cue than after it), and its mass: a
            # (3, L) x (L, blocks) product, far below BLAS's threading threshold.  The
            # posterior is kept unnormalised (the transitions keep its mass, so this mass is
            # the last frame's normaliser) and rescaled only when it drifts far from 1.
            sy, cx, mass = (sincos @ new.reshape(nb, L).T).sum(axis=1).tolist()
            if not (1e-100 < mass < 1e100):
                if not math.isfinite(mass) or mass <= 0:
                    new[:] = self.init_
                    sy, cx, mass = (sincos @ new.reshape(nb, L).T).sum(axis=1).tolist()
                else:
                    new *= 1.0 / mass
                    sy, cx, mass = sy / mass, cx / mass, 1.0
            # the observation (ObservationModel.apply): non-beat states have likelihood 1
            lki = lk[i]
            new[beat_idx] *= lki[1]
            new[down_idx] *= lki[2]
            new[harm_idx] *= lki[3]
            if bar_idx is not None:
                for j, idx in enumerate(bar_idx, 4):
                    new[idx] *= lki[j]
            self._spare, self._a = self._a, new
            f = self._frame
            active = self._activity > self.activity_threshold
            # confidence: concentration of the beat phase (resultant length), over ~2 s
            self._conf += (math.hypot(sy, cx) / mass - self._conf) / conf_len
            psi = math.atan2(sy, cx)
            psi = psi / two_pi % 1.0
            wrapped = psi < self._prev_pos - 0.5
            self._prev_pos = psi
            if learned and f - self._last_beat_frame > 2:
                # the strongest activation since the last beat (not its own peak's tail)
                self._evidence = max(self._evidence, acts[i])
            if active and wrapped and (not learned or self._evidence >= ev_min):
                n = self._interval_list[int(np.argmax(new))]  # tempo of the most probable state
                if f - self._last_beat_frame >= 0.6 * n:
                    self._evidence = 0.0
                    # label the beat by the most probable (meter, beat in bar) of the states
                    # that have just started a beat
                    w = new[self._early]
                    g = np.bincount(self._group[self._early], weights=w,
                                    minlength=self._n_groups)
                    m, b = self._groups[int(np.argmax(g))]
                    t = f / self.fps_ + self.offset_
                    self._beats.append(t)
                    self._bib.append(b + 1)
                    self._meters.append(m)
                    self._last_beat_frame = f
                    events.append(BeatEvent(t, b + 1, 60.0 * self.fps_ / n, m))
            self._frame += 1
        self._started, self._active = True, active
        return events

    @property
    def last_activation(self) -> list[float]:
        """``P(beat) + P(downbeat)`` of each frame of the last :meth:`process_frames` (or
        :meth:`process_online`) call, as the learned activation gave them (empty with the
        hand-made cues); e.g. for :meth:`livedance.audio.musicgate.MusicGate.process_frames`."""
        return list(self._act_sum) if self.act_ is not None else []

    @property
    def report(self) -> BeatReport:
        """The tracker's view after the last block (computed on access)."""
        r = BeatReport(time=self._frame / self.fps_, beats=np.asarray(self._beats),
                       beat_in_bar=np.asarray(self._bib, dtype=int))
        if not self._started:
            return r
        active = self._active
        sp = self.space_
        # tempo: the posterior-weighted beat interval around the most probable tempo (within
        # two grid steps, so that a half- or double-tempo hypothesis does not pull it)
        pt = np.bincount(sp.tempo, weights=self._a, minlength=len(sp.intervals))
        k = int(np.argmax(pt))
        lo, hi = max(k - 2, 0), k + 3
        w = pt[lo:hi]
        n = float(w @ sp.intervals[lo:hi] / w.sum()) if w.sum() > 0 else float(sp.intervals[k])
        g = np.bincount(self._group, weights=self._a, minlength=self._n_groups)
        m, b = self._groups[int(np.argmax(g))]  # most probable (meter, beat in bar)
        psi = self._prev_pos  # beat phase in [0, 1), circular mean of the posterior
        now = (self._frame - 1) / self.fps_ + self.offset_
        r.bpm = 60.0 * self.fps_ / n
        r.meter = m
        r.position = b + psi
        r.next_beat = now + (1.0 - psi) * n / self.fps_
        r.next_downbeat = now + ((m - b - 1) + (1.0 - psi)) * n / self.fps_
        r.active = active
        r.confidence = float(np.clip(self._conf, 0.0, 1.0)) if active else 0.0
        return r

    def result(self) -> BeatResult:
        """Everything tracked since :meth:`reset`, as a :class:`BeatResult`."""
        F = np.concatenate(self._onsets) if self._onsets else np.zeros((0, 3), np.float32)
        res = _result(np.asarray(self._beats), np.asarray(self._bib, dtype=int), F, self.fps_)
        if self._meters:
            # the meter the tracker held for most of the second half of the stream
            res.meter = int(np.bincount(self._meters[len(self._meters) // 2:]).argmax())
        return res

    def process(self, y: np.ndarray) -> BeatResult:
        """Track a whole signal causally (the same beats as block-by-block feeding)."""
        self.reset()
        self.process_online(y, last=True)
        return self.result()


class OfflineBeatTracker(_BarPointer):
    """Whole-file beat, downbeat and meter tracker: Viterbi decoding of the bar pointer.

    ``activation="default"`` is the shipped *look-ahead* activation
    (``beat_activation_offline.npz``: the same features over frames 0.5 s either side),
    which measures better offline than the causal one; pass a causal
    :class:`~livedance.audio.activation.BeatActivation` (or its path) to decode exactly the
    online tracker's evidence."""

    # offline the bar-line chroma cue costs downbeats at 2 (at 0 a 180 BPM tune decodes at a
    # third of its tempo), and the look-ahead activation needs no delayed bar-line model
    _LEARNED = {"transition_lambda": 45.0, "tempo_floor": 1e-3, "harm_gain": 1.0,
                "tempo_prior": 2.0, "down_act_gain": 1.0, "offset": 0.0, "bar_activation": None}

    @staticmethod
    def _default_weights() -> Path:
        return default_weights_path(offline=True)

    def process(self, y: np.ndarray) -> BeatResult:
        """Track a whole signal ``(n,)`` at ``sr``; returns a :class:`BeatResult`."""
        self._reset_observations()
        return self.process_frames(self.onset.process(y))

    def process_frames(self, F: np.ndarray) -> BeatResult:
        """Decode whole-signal onset frames ``(n, n_features)`` of :attr:`onset` (what
        :meth:`process` does after the front end)."""
        self._reset_observations()
        if len(F) == 0:
            return _result(np.zeros(0), np.zeros(0, int), F[:, :3], self.fps_)
        lk = self._likelihoods(F, whole=True)
        bar = self._bar_factors(F) if self.bact_ is not None else None
        F = F[:, :3]
        sp = self.space_
        n = len(F)
        back = np.zeros((max(n - 1, 0),) + self.first_all_.shape, dtype=np.int16)
        d = self.init_.copy()
        logp = 0.0
        for i in range(n):
            if i > 0:
                d, back[i - 1] = self._viterbi_step(d)
            self.obs_.apply(d, lk[i])
            if bar is not None:
                for j, idx in enumerate(self.bar_idx_):
                    d[idx] *= bar[i, j]
            mx = d.max()
            if mx > 0 and np.isfinite(mx):
                d = d / mx
                logp += np.log(mx)
            else:
                d = self.init_.copy()
        self.log_prob_ = float(logp)
        # backtrack: within a beat the predecessor is the previous position; at a beat's
        # first state it is the last state of the source beat, at the stored tempo
        slot = np.full(sp.n_states, -1, dtype=np.int64)
        slot[self.first_all_.ravel()] = np.arange(self.first_all_.size)
        K = self.first_all_.shape[1]
        path = np.empty(n, dtype=np.int64)
        s = int(np.argmax(d))
        path[-1] = s
        for i in range(n - 1, 0, -1):
            if sp.pos[s] > 0:
                s -= 1
            else:
                r, k = divmod(int(slot[s]), K)
                s = int(self.last_all_[self.src_[r], back[i - 1][r, k]])
            path[i - 1] = s
        # the same activity gate as online: a 1 s exponential mean of the flux
        a = 1.0 / self.fps_
        act = lfilter([a], [1.0, -(1.0 - a)], F[:, 0].astype(np.float64))
        starts = np.nonzero((sp.pos[path] == 0) & (act > self.activity_threshold))[0]
        beats = starts / self.fps_ + self.offset_
        bib = sp.beat[path[starts]] + 1
        res = _result(beats, bib, F, self.fps_)
        if len(starts):
            res.meter = int(np.bincount(sp.meter[path[starts]]).argmax())  # the decoded meter
        return res


def _result(beats: np.ndarray, bib: np.ndarray, F: np.ndarray, fps: float) -> BeatResult:
    if len(beats) >= 2:
        ibi = np.diff(beats)
        bpm = 60.0 / np.append(ibi, ibi[-1])
    else:
        bpm = np.full(len(beats), np.nan)
    if len(bib):
        # meter: the most common bar length between consecutive downbeats
        down = np.nonzero(bib == 1)[0]
        lens = np.diff(down)
        meter = int(np.bincount(lens).argmax()) if len(lens) else int(bib.max())
    else:
        meter = 4
    return BeatResult(np.asarray(beats, float), np.asarray(bib, int), bpm, meter, F, fps)
