"""Observation models of the bar pointer: per-frame likelihoods of every state.

Two kinds (the tracker uses one):

* :class:`ObservationModel`, the hand-made onset cues of
  :class:`~livedance.audio.onset.OnsetFeatures`: on the first ``1/obs_lambda`` of a beat the
  broadband and the low-band flux are expected high, on a downbeat the low-band flux (kick,
  bass) higher still, and ``harm_window - 1`` frames after a bar line the harmonic-change cue
  (chords change on bar lines).  Each cue, normalised by its running mean, has a Gamma density
  per state class (measured on ChoreoNet and tutorial music, not on GTZAN), so that no
  hypothesis is rewarded merely for having more beats or bars;
* :class:`ActivationObservationModel`, the learned, strictly causal per-frame
  ``(P(beat), P(downbeat))`` of :class:`~livedance.audio.activation.BeatActivation`, used as
  madmom's DBN does: on the first ``1/obs_lambda`` of a beat a beat state has likelihood
  ``P(beat)``, a downbeat state ``P(downbeat)``, every other state
  ``(1 - P(beat) - P(downbeat)) / (obs_lambda - 1)``; times the Gamma harmonic-change factor
  of the first kind (``harm_gain``); online also a delayed bar-line factor (a second, causal
  activation with a ``target_delay``).

Both give per frame a short row of factors relative to a non-beat state (non-beat, beat,
downbeat, harmonic[, bar line per meter]); the state classes they apply to are
:attr:`ObservationModel.beat_idx`, ``down_idx``, ``harm_idx`` and
:attr:`ActivationObservationModel.bar_idx`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter
from scipy.special import gammaln

from livedance.audio.activation import BeatActivation
from livedance.audio.beats.state_space import BarStateSpace

__all__ = ["ActivationObservationModel", "ObservationModel", "gamma_log_ratio"]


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

    Parameters
    ----------
    space : BarStateSpace
    fps : float
        Frame rate (frames/s).
    obs_lambda : float
        The first ``1 / obs_lambda`` of a beat are its "beat" frames.
    beat_gain, down_gain, harm_gain, low_gain : float
        Weights of the beat (flux), downbeat (low band) and harmonic ratios, and of the
        low-band ratio within the beat one.
    harm_lag : int
        Frames after a bar line where the harmonic-change cue peaks.
    norm_seconds : float
        Span of the cues' running means (s).
    floors : tuple of 3 float
        Added to the running means before dividing.
    min_width : int
        Beat frames at least.
    round_up : bool
        Round the beat width up past a quarter frame (else to the nearest frame).

    Attributes
    ----------
    cls : ndarray, shape (n_states,), int
        Class of every state: 0 non-beat, 1 beat, 2 downbeat.
    beat_idx, down_idx, harm_idx : ndarray, int
        States of class 1, of class 2, and ``harm_lag`` frames after a bar line.
    gamma_terms : tuple of 7 ndarray, shape (4,)
        The terms of :func:`gamma_log_ratio` that do not depend on ``u``, per ratio (flux,
        low band, downbeat, harmonic): ``(k1 - k0, theta1, theta0, gammaln(k1), gammaln(k0),
        k1 log theta1, k0 log theta0)``.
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
        self.gamma_terms = (k1 - k0, th1, th0, gammaln(k1), gammaln(k0), k1 * np.log(th1),
                        k0 * np.log(th0))
        self._cols = np.array([0, 1, 1, 2])  # the cue of each ratio
        self.reset()

    def reset(self) -> None:
        """Forget the running means (a new stream)."""
        self._mean: np.ndarray | None = None

    def normalise(self, F: np.ndarray) -> np.ndarray:
        """Causal running normalisation of the cues (streaming: call in stream order).

        Each frame is divided by the exponential mean of the frames *before* it plus a floor.

        Parameters
        ----------
        F : ndarray, shape (n, 3)
            Onset cues (flux, low-band flux, harmonic change).

        Returns
        -------
        z : ndarray, shape (n, 3)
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
        """Per frame: likelihood of a non-beat, beat, downbeat state and the harmonic factor,
        relative to a non-beat state.

        Parameters
        ----------
        z : ndarray, shape (n, 3)
            Normalised cues (:meth:`normalise`).

        Returns
        -------
        ndarray, shape (n, 4)
        """
        u = np.maximum(np.log1p(z[:, self._cols]), 0.01)
        dk, th1, th0, g1, g0, l1, l0 = self.gamma_terms
        # = gamma_log_ratio(u, *self._gp), the same arithmetic in the same order
        r = dk * np.log(u) - u / th1 + u / th0 - g1 + g0 - l1 + l0  # (n, 4)
        out = np.zeros((len(z), 4))
        out[:, 1] = self.beat_gain * (r[:, 0] + self.low_gain * r[:, 1])
        out[:, 2] = out[:, 1] + self.down_gain * r[:, 2]
        out[:, 3] = self.harm_gain * r[:, 3]
        np.minimum(np.maximum(out, -50.0, out=out), 50.0, out=out)  # clipped to ±50
        return np.exp(out, out=out)

    def frame(self, lk: np.ndarray) -> np.ndarray:
        """State likelihood ``(n_states,)`` from one row ``lk`` ``(4,)`` of
        :meth:`likelihoods`."""
        L = lk[:3][self.cls]
        L[self.harm_idx] *= lk[3]
        return L

    def apply(self, a: np.ndarray, lk: np.ndarray) -> None:
        """Multiply ``a`` in place by the likelihoods of one frame (same as ``a *= frame(lk)``,
        touching only the few beat and harmonic states: non-beat states have likelihood 1)."""
        a[self.beat_idx] *= lk[1]
        a[self.down_idx] *= lk[2]
        a[self.harm_idx] *= lk[3]


class ActivationObservationModel:
    """Per-frame likelihoods from the learned activation (madmom's DBN observation).

    A beat state has likelihood ``p_b``, a downbeat state ``p_d``, a non-beat state
    ``(1 - p_b - p_d) / (obs_lambda - 1)``, with the beat-or-not ratio ``(p_b + p_d) / p_non``
    raised to ``act_gain`` and the which-beat share ``p_b / (p_b + p_d)`` (or ``p_d / ...``)
    to ``down_act_gain``; times the Gamma harmonic-change factor of ``cues`` (on the
    activation's normalised harmonic cue) if ``harm_gain > 0``.

    With a ``bar`` activation (causal, with a ``target_delay`` ``D``: at frame ``t`` it judges
    frame ``t - D`` having heard ``D`` frames past it), every row also carries, per meter, the
    factor ``(q / pi) ** bar_gain`` of the states a bar line passed ``D`` frames ago
    (:attr:`bar_idx`), ``q`` its downbeat share of the beat mass and ``pi`` the prior share
    (``bar_prior``, default ``1 / meter``).

    Parameters
    ----------
    cues : ObservationModel
        The state classes (beat, downbeat and harmonic states) and the harmonic Gamma ratio.
    act : BeatActivation
        The beat activation (fitted).
    obs_lambda, act_gain, down_act_gain, harm_gain : float
        See above.
    bar : BeatActivation or None
        The delayed bar-line activation.
    bar_gain : float
    bar_prior : float or None

    Attributes
    ----------
    bar_idx : list of ndarray, int, or None
        Per meter (``cues.space.meters`` order), the states a bar line passed ``D`` frames ago.
    bar_pi : list of float or None
        Per meter, the prior downbeat share of the beat mass.
    bar_shared : bool
        The bar activation reuses the beat activation's base features
        (:meth:`~livedance.audio.activation.BeatActivation.process_rows_from`).
    act_sum : ndarray or list of float, shape (n,)
        ``P(beat) + P(downbeat)`` of the frames of the last call (an array after
        :meth:`likelihoods`, a list after :meth:`rows`).
    """

    def __init__(self, cues: ObservationModel, act: BeatActivation, obs_lambda: float,
                 act_gain: float, down_act_gain: float, harm_gain: float,
                 bar: BeatActivation | None = None, bar_gain: float = 2.0,
                 bar_prior: float | None = None):
        self.cues, self.act, self.bar = cues, act, bar
        self.obs_lambda = obs_lambda
        self.act_gain = act_gain
        self.down_act_gain = down_act_gain
        self.harm_gain = harm_gain
        self.bar_gain = bar_gain
        # the harmonic ratio's constants (k1 - k0, theta1, theta0, the rest) as Python floats
        dk, th1, th0, g1, g0, l1, l0 = (float(v[3]) for v in cues.gamma_terms)
        self._harm = (dk, th1, th0, -g1 + g0 - l1 + l0)
        self.bar_idx: list[np.ndarray] | None = None
        self.bar_pi: list[float] | None = None
        self.bar_shared = False
        if bar is not None:
            self._set_bar(bar, bar_prior)
        self.act_sum: np.ndarray | list[float] = []

    def _set_bar(self, bar: BeatActivation, bar_prior: float | None) -> None:
        sp = self.cues.space
        meters = sp.meters
        D = bar.target_delay
        if not bar.causal or not 0 < D < min(meters) * sp.intervals[0]:
            raise ValueError("the bar activation must be causal with 0 < target_delay < "
                             "the shortest bar")
        if bar.n_bands_ != self.act.n_bands_:
            raise ValueError("the bar activation expects other onset frames")
        # the same base features as the beat activation: computed once, by it
        self.bar_shared = bar.shares_base(self.act)
        if self.bar_shared:
            self.act.keep_history(max(bar.lags))
        # per meter: the states a bar line passed exactly ``target_delay`` frames ago,
        # and the prior share of downbeats among beats (1 / meter)
        at_bar = sp.since_bar == D
        self.bar_idx = [np.nonzero(at_bar & (sp.meter == m))[0] for m in meters]
        self.bar_pi = [1.0 / m if bar_prior is None else float(bar_prior) for m in meters]

    def reset(self) -> None:
        """Start a new stream (both activations)."""
        self.act.reset()
        if self.bar is not None:
            self.bar.reset()

    def likelihoods(self, F: np.ndarray, whole: bool = False) -> np.ndarray:
        """Ratios of the beat activation's frames, as arrays.

        Parameters
        ----------
        F : ndarray, shape (n, 3 + n_bands)
            Onset frames (``bands=True``).
        whole : bool
            ``F`` is a whole stream (:meth:`BeatActivation.predict`, which may look ahead);
            else the next frames of one (streaming: call in stream order).

        Returns
        -------
        ndarray, shape (n, 4)
            Non-beat (1), beat, downbeat and harmonic factors, relative to a non-beat state.
        """
        act = self.act
        if whole:
            P = act.predict(F).astype(np.float64)
        else:
            P = act.process_online(F).astype(np.float64)
        u = act.last_cues_  # the normalised cues of these frames
        self.act_sum = P[:, 0] + P[:, 1]
        P = np.maximum(P, 1e-6)
        pbd = P[:, 0] + P[:, 1]
        pn = np.maximum(1.0 - pbd, 1e-4) / (self.obs_lambda - 1.0)
        out = np.empty((len(F), 4))
        out[:, 0] = 1.0
        r = np.log(P / pbd[:, None])  # which kind of beat
        r *= self.down_act_gain
        r += (self.act_gain * np.log(pbd / pn))[:, None]  # a beat or not
        np.exp(np.minimum(r, 50.0), out=out[:, 1:3])
        if self.harm_gain > 0:
            # the Gamma harmonic-change ratio of ObservationModel, on the activation's
            # normalised harmonic cue (its running mean is over context_seconds)
            h = np.maximum(u[:, 2].astype(np.float64), 0.01)
            dk, th1, th0, g1, g0, l1, l0 = (v[3] for v in self.cues.gamma_terms)
            r = dk * np.log(h) - h / th1 + h / th0 - g1 + g0 - l1 + l0
            r *= self.harm_gain
            np.exp(np.minimum(np.maximum(r, -50.0), 50.0), out=out[:, 3])
        else:
            out[:, 3] = 1.0
        return out

    def rows(self, F: np.ndarray) -> list[list[float]]:
        """:meth:`likelihoods` of the next frames computed row by row on Python floats, with
        the bar-line factors appended (the online path: the same arithmetic whatever the block
        size, and cheaper than numpy on the one or two frames a block brings).

        Parameters
        ----------
        F : ndarray, shape (n, 3 + n_bands)
            The next onset frames of the stream.

        Returns
        -------
        list of n lists of ``4 + n_meters`` (with a bar activation) or 4 floats
        """
        if len(F) > 4096 and self.bar is not None and self.bar_shared:
            # the shared base features are kept for one chunk of frames at a time
            rows, sums = [], []
            for s in range(0, len(F), 4096):
                rows += self.rows(F[s:s + 4096])
                sums += self.act_sum
            self.act_sum = sums
            return rows
        act = self.act
        P = act.process_rows(F)
        harm = act.last_cues_[:, 2].tolist()
        g, dg, hg = self.act_gain, self.down_act_gain, self.harm_gain
        inv = 1.0 / (self.obs_lambda - 1.0)
        dk, th1, th0, hc = self._harm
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
        self.act_sum = [pb + pd for pb, pd in P]
        if self.bar is not None:
            # the delayed bar-line evidence: did a bar start target_delay frames ago?
            # (q: its downbeat share of the beat mass, pulled to the prior when no beat)
            bg = self.bar_gain
            Q = (self.bar.process_rows_from(act, len(F)) if self.bar_shared
                 else self.bar.process_rows(F))
            for row, (qb, qd) in zip(rows, Q, strict=True):
                for pi in self.bar_pi:
                    q = (qd + 0.05 * pi) / (qb + qd + 0.05)
                    row.append(exp(min(max(bg * log(q / pi), -50.0), 50.0)))
        return rows

    def bar_factors(self, F: np.ndarray) -> np.ndarray:
        """Whole-signal factors of the states a bar line passed ``target_delay`` frames ago
        (the arithmetic of :meth:`rows`).

        Parameters
        ----------
        F : ndarray, shape (n, 3 + n_bands)
            A whole stream's onset frames.

        Returns
        -------
        ndarray, shape (n, n_meters)
        """
        Q = self.bar.predict(F).astype(np.float64)
        out = np.empty((len(Q), len(self.bar_idx)))
        for j, pi in enumerate(self.bar_pi):
            q = (Q[:, 1] + 0.05 * pi) / (Q[:, 0] + Q[:, 1] + 0.05)
            out[:, j] = np.exp(np.minimum(np.maximum(self.bar_gain * np.log(q / pi), -50.0),
                                          50.0))
        return out
