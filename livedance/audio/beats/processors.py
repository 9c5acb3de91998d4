"""The beat trackers: forward filtering (online) and Viterbi decoding (offline) of the bar
pointer, on a shared base that builds the front end, state space, observation and transition
models from the hyper-parameters."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.signal import lfilter

from livedance.audio.activation import BeatActivation, default_weights_path
from livedance.audio.beats.observation import ActivationObservationModel, ObservationModel
from livedance.audio.beats.results import BeatEvent, BeatReport, BeatResult
from livedance.audio.beats.state_space import BarStateSpace
from livedance.audio.beats.transition import BarTransitionModel
from livedance.audio.onset import ANALYSIS_SR, OnsetFeatures
from livedance.stream import Stage

__all__ = ["OfflineBeatTracker", "OnlineBeatTracker"]


class _BarPointer:
    """Shared hyper-parameters, front end, state space, observation and transition models.

    ``activation``: ``"default"`` (the shipped learned activation), a
    :class:`~livedance.audio.activation.BeatActivation` or the path of its ``.npz``, or
    ``None`` for the hand-made Gamma cues.  With the learned activation: ``act_gain`` and
    ``down_act_gain`` weight its beat-or-not and downbeat-or-beat ratios; beat regions are the
    first ``interval / obs_lambda`` frames rounded up past a quarter frame (at least
    ``beat_frames``); online, a beat is only emitted if the activation reached
    ``beat_evidence`` since the previous one (no beats extrapolated into silence after the
    music).  ``bridge_confidence``: within a run of beats, a beat whose activation stayed
    below ``beat_evidence`` (a quiet beat: the bar pointer passed it, the network did not hear
    it) is still emitted when the beat phase is that concentrated (``report.confidence``) and
    the previous beat was emitted on evidence at most 1.5 beats before, and the music went on
    between them (their mean onset flux above ``activity_threshold``): the run is not broken by
    a missed beat, but no more than one beat in a row is bridged, and none into the silence
    after the music (``None``: never bridge).  ``bar_activation`` (``"auto"``: the shipped
    one online, none offline; or a causal
    :class:`~livedance.audio.activation.BeatActivation` with a ``target_delay`` ``D``, or its
    path, or ``None``) is the delayed bar-line evidence: at frame ``t`` it judges
    frame ``t - D`` having heard ``D`` frames past it, and the states a bar line passed ``D``
    frames ago are weighted by ``(q / pi) ** bar_gain``, ``q`` its downbeat share of the beat
    mass and ``pi`` the prior share (``bar_prior``, default ``1 / meter``).
    ``offset`` (s, added to beat times), ``transition_lambda``, ``tempo_floor``,
    ``tempo_prior`` (strength of a log-normal preference for tempi near 120 BPM at every
    beat), ``harm_gain``, ``down_act_gain`` default per tracker and front end (``_LEARNED``,
    ``_CUES``; measured with bench/beats.py, the learned ones cross-validated by piece).

    Attributes
    ----------
    act_, bact_ : BeatActivation or None
        The beat activation (``None``: the Gamma cues) and the delayed bar-line activation.
    onset : OnsetFeatures
        The front end.
    fps_ : float
        Its frame rate (frames/s).
    space_ : BarStateSpace
    obs_ : ObservationModel
        The Gamma cues, and the state classes every observation applies to.
    act_obs_ : ActivationObservationModel or None
        The learned activation's observation (with the learned activation).
    transition_ : BarTransitionModel
    init_ : ndarray, shape (n_states,)
        Initial distribution: uniform over tempo and phase.
    tempo_floor_, down_act_gain_, harm_gain_, transition_lambda_, offset_, tempo_prior_ : float
        The hyper-parameters in use (the defaults filled in).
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
                 bridge_confidence: float | None = 0.95,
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
        self.bar_activation = bar_activation
        self.bar_gain = bar_gain
        self.bar_prior = bar_prior
        self.beat_frames = beat_frames
        self.beat_evidence = beat_evidence
        self.bridge_confidence = bridge_confidence
        self.act_ = self._load_activation(activation)
        defaults = self._LEARNED if self.act_ is not None else self._CUES
        self._fill_defaults(defaults)
        self.bact_ = self._load_bar_activation(
            defaults["bar_activation"] if bar_activation == "auto" else bar_activation)
        self._make_front_end()
        self.space_ = BarStateSpace(self.fps_, min_bpm, max_bpm, n_tempi, self.meters)
        self._make_observations(defaults["harm_gain"] if harm_gain is None else harm_gain)
        self.transition_ = BarTransitionModel(self.space_, self.transition_lambda_,
                                              self.tempo_floor_, self.tempo_prior_,
                                              self.meter_change)
        sp = self.space_
        init = 1.0 / sp.interval_of_state  # uniform over tempo and phase
        self.init_ = init / init.sum()
        self._make_state_tables()

    # ------------------------------------------------------------------ construction steps
    @staticmethod
    def _default_weights() -> Path:
        return default_weights_path()

    def _load_activation(self, activation) -> BeatActivation | None:
        """The beat activation ``activation`` names (``None``: the Gamma cues)."""
        if activation is None:
            return None
        if isinstance(activation, BeatActivation):
            return activation
        return BeatActivation.load(self._default_weights() if activation == "default"
                                   else activation)

    def _load_bar_activation(self, bar_activation) -> BeatActivation | None:
        """The delayed bar-line activation (only with a learned beat activation)."""
        if bar_activation is None or self.act_ is None:
            return None
        if isinstance(bar_activation, BeatActivation):
            return bar_activation
        return BeatActivation.load(default_weights_path(bar=True)
                                   if bar_activation == "default" else bar_activation)

    def _fill_defaults(self, defaults: dict) -> None:
        """The hyper-parameters in use: the ones given, else the tracker's defaults."""

        def pick(name, value):
            return defaults[name] if value is None else value

        self.tempo_floor_ = float(pick("tempo_floor", self.tempo_floor))
        self.down_act_gain_ = float(pick("down_act_gain", self.down_act_gain))
        self.beat_frames_ = 1 if self.beat_frames is None else int(self.beat_frames)
        self.harm_gain_ = float(pick("harm_gain", self.harm_gain))
        self.transition_lambda_ = float(pick("transition_lambda", self.transition_lambda))
        self.offset_ = float(pick("offset", self.offset))
        self.tempo_prior_ = float(pick("tempo_prior", self.tempo_prior))

    def _make_front_end(self) -> None:
        """The onset front end, checked against the activation's input."""
        self.onset = OnsetFeatures(self.sr, fps=self.fps, harm_window=self.harm_window,
                                   bands=self.act_ is not None)
        self.fps_ = self.onset.fps
        if self.act_ is not None and (self.act_.n_bands_ != self.onset.n_bands
                                      or abs(self.act_.fps_ - self.fps_) > 1e-6):
            raise ValueError(f"beat activation expects {self.act_.n_bands_} bands at "
                             f"{self.act_.fps_:g} fps, the front end gives "
                             f"{self.onset.n_bands} at {self.fps_:g}")

    def _make_observations(self, harm_gain: float) -> None:
        """The Gamma cue model (always: it holds the state classes) and, with the learned
        activation, its observation model."""
        self.obs_ = ObservationModel(self.space_, self.fps_, self.obs_lambda, self.beat_gain,
                                     self.down_gain, harm_gain, self.low_gain,
                                     self.harm_window - 1, self.norm_seconds,
                                     min_width=self.beat_frames_,
                                     round_up=self.act_ is not None)
        self.act_obs_ = None
        if self.act_ is not None:
            self.act_obs_ = ActivationObservationModel(
                self.obs_, self.act_, self.obs_lambda, self.act_gain, self.down_act_gain_,
                self.harm_gain_, bar=self.bact_, bar_gain=self.bar_gain,
                bar_prior=self.bar_prior)

    def _make_state_tables(self) -> None:
        """Per-state tables of the online read-out: (meter, beat) groups, beat phase."""
        sp = self.space_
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

    # ------------------------------------------------------------------ observations
    def _likelihoods(self, F: np.ndarray, whole: bool = False) -> np.ndarray:
        """Observation ratios ``(n, 4)`` (non-beat, beat, downbeat, harmonic factor; relative
        to a non-beat state) of onset frames ``F`` ``(n, n_features)`` (streaming unless
        ``whole``: call in stream order): :meth:`ActivationObservationModel.likelihoods`, or
        without the learned activation the Gamma cues of :class:`ObservationModel`."""
        if self.act_obs_ is None:
            return self.obs_.likelihoods(self.obs_.normalise(F))
        return self.act_obs_.likelihoods(F, whole)

    def _reset_observations(self) -> None:
        self.onset.reset()
        self.obs_.reset()
        if self.act_obs_ is not None:
            self.act_obs_.reset()


class OnlineBeatTracker(_BarPointer, Stage):
    """Causal beat, downbeat, tempo and meter tracker (forward filtering of the bar pointer).

    A :class:`~livedance.stream.Stage`: feed blocks of samples (mono, any size, at ``sr``)
    with :meth:`process_online`, end the stream with :meth:`finish`; each returns the new
    :class:`BeatEvent` s, and :attr:`report` gives the current :class:`BeatReport`.
    :meth:`process` runs a whole signal through the same path (the same beats whatever the
    block size) and returns its events; :meth:`result` returns what was tracked so far as a
    :class:`BeatResult`, and :meth:`track` is :meth:`process` then :meth:`result`.  A beat is
    reported at the frame where the circular mean of the beat phase over the predicted
    posterior wraps, at least 0.6 beat after the previous one, while music is playing (the 1 s
    mean of the flux above ``activity_threshold``) and, with the learned activation, with
    ``beat_evidence`` heard since the previous beat or bridged (``bridge_confidence``).
    ``report.confidence`` is the
    concentration of the beat phase (resultant length in [0, 1], averaged over ~2 s): ~0.4 on
    white noise, > 0.9 on clear beats.

    ``keep``: on an endless stream (the live engine), keep only the last ``keep`` beats and
    blocks of onset cues for :meth:`result` (``None``: everything since :meth:`reset`).
    """

    def __init__(self, sr: int = ANALYSIS_SR, keep: int | None = None, **kwargs):
        super().__init__(sr, **kwargs)
        if self.act_ is not None and not self.act_.causal:
            raise ValueError("the online tracker needs a causal activation (no negative lags)")
        if keep is not None and keep < 1:
            raise ValueError("keep must be >= 1 (or None)")
        self.keep = keep
        self._T_base = self.transition_.T
        self.reset()

    def reset(self) -> None:
        """Start a new stream."""
        self._reset_observations()
        self.transition_.T, self._hint_end = self._T_base, None
        self._a = self.init_.copy()
        self._spare = np.empty_like(self._a)  # the next posterior is written here
        self._frame = 0
        self._beats: list[float] = []
        self._bib: list[int] = []
        self._meters: list[int] = []
        self._last_beat_frame = -10**9
        self._bridged = False  # the last beat was bridged (emitted without evidence)
        self._flux_since = 0.0  # onset flux summed since the last beat
        self._evidence = 0.0  # learned activation: its maximum since the last beat
        self._prev_pos = 0.0
        self._activity = 0.0
        self._conf = 0.0
        self._onsets: list[np.ndarray] = []
        self._started = False  # a frame has been filtered
        self._active = False
        self._last_act = []  # the activation of the last frames fed (last_activation)

    def hint_tempo(self, bpm: float, seconds: float = 8.0, width: float = 0.06,
                   strength: float = 1e-3) -> None:
        """A tempo hint (a tap tempo): pull the tracker towards tempo ``bpm``.

        Every state's probability is multiplied by a weight of its tempo, ``1`` at ``bpm``
        falling off as a Gaussian of ``width`` octaves in log-tempo to ``strength`` far from
        it; for the next ``seconds`` the same weight multiplies the tempo transitions at every
        beat boundary (a tempo prior, as the offline tracker's around 120 BPM), so that the
        music cannot pull the tracker straight back.  The phase and the bar position are
        left alone: the hint decides between tempo hypotheses (a half- or double-tempo
        lock), it does not say where the beats are.  Measured in ``bench/show.py``.
        """
        if not (np.isfinite(bpm) and bpm > 0):
            raise ValueError("bpm must be a positive number")
        sp = self.space_
        tb = sp.bpm(np.arange(len(sp.intervals)))
        w = strength + (1.0 - strength) * np.exp(-0.5 * (np.log2(tb / bpm) / width) ** 2)
        self._a *= w[sp.tempo]
        self.transition_.T = self._T_base * w[None, :]
        self._hint_end = self._frame + int(round(seconds * self.fps_))

    def process_online(self, block: np.ndarray) -> list[BeatEvent]:
        """Feed the next block of samples ``(k,)`` (mono, at ``sr``); return the beats found
        in it."""
        return self.process_frames(self.onset.process_online(block))

    def finish(self) -> list[BeatEvent]:
        """End of stream: the beats in the front end's last frames (its resampler's tail)."""
        return self.process_frames(self.onset.finish())

    def process(self, y: np.ndarray) -> list[BeatEvent]:
        """Track a whole signal ``(n,)`` causally; return its beats (the same as any
        block-by-block feeding followed by :meth:`finish`)."""
        self.reset()
        return self.process_frames(self.onset.process(y))

    def track(self, y: np.ndarray) -> BeatResult:
        """Track a whole signal ``(n,)`` causally → :class:`BeatResult` (:meth:`process`,
        then :meth:`result`)."""
        self.process(y)
        return self.result()

    def process_frames(self, F: np.ndarray) -> list[BeatEvent]:
        """Feed the next onset frames ``(k, n_features)`` of :attr:`onset` (what
        :meth:`process_online` does after the front end); return the beats found."""
        events: list[BeatEvent] = []
        if len(F) == 0:
            self._last_act: list[float] = []
            return events
        if self._hint_end is not None and self._frame >= self._hint_end:
            self.transition_.T, self._hint_end = self._T_base, None  # the hint has run out
        ao = self.act_obs_
        learned = ao is not None
        if learned:
            lk = ao.rows(F)
            acts = ao.act_sum
            self._last_act = list(acts)
        else:
            lk = self._likelihoods(F).tolist()
        ev_min = self.beat_evidence
        bridge_min = math.inf if self.bridge_confidence is None else self.bridge_confidence
        F = F[:, :3]
        self._onsets.append(F)
        flux = F[:, 0].tolist()
        a = 1.0 / self.fps_
        obs, sincos = self.obs_, self._sincos_block
        step = self.transition_.forward_step
        nb, L = self.n_blocks_, self._block
        beat_idx, down_idx, harm_idx = obs.beat_idx, obs.down_idx, obs.harm_idx
        bar_idx = ao.bar_idx if learned and ao.bar is not None else None
        conf_len = 2.0 * self.fps_
        two_pi = 2 * np.pi
        for i in range(len(F)):
            self._activity += a * (flux[i] - self._activity)
            self._flux_since += flux[i]
            new = step(self._a, out=self._spare)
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
            if active and wrapped:
                n = self._interval_list[int(np.argmax(new))]  # tempo of the most probable state
                since = f - self._last_beat_frame
                heard = not learned or self._evidence >= ev_min
                # a quiet beat inside a confident run (see the class docstring)
                bridge = not heard and not self._bridged and since <= 1.5 * n and \
                    self._conf >= bridge_min and \
                    self._flux_since >= self.activity_threshold * since
                if (heard or bridge) and since >= 0.6 * n:
                    self._bridged = bridge
                    self._flux_since = 0.0
                    strength = self._evidence if learned else math.nan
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
                    events.append(BeatEvent(t, b + 1, 60.0 * self.fps_ / n, m, strength))
            self._frame += 1
        self._started, self._active = True, active
        k = self.keep
        if k is not None:  # an endless stream: what result() reports is bounded
            for hist in (self._onsets, self._beats, self._bib, self._meters):
                if len(hist) > 2 * k:
                    del hist[: len(hist) - k]
        return events

    @property
    def last_activation(self) -> list[float]:
        """``P(beat) + P(downbeat)`` of each frame of the last :meth:`process_frames` (or
        :meth:`process_online`) call, as the learned activation gave them (empty with the
        hand-made cues); e.g. for :meth:`livedance.audio.musicgate.MusicGate.process_frames`."""
        return list(self._last_act) if self.act_ is not None else []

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
        res = BeatResult.from_beats(np.asarray(self._beats), np.asarray(self._bib, dtype=int),
                                    F, self.fps_)
        if self._meters:
            # the meter the tracker held for most of the second half of the stream
            res.meter = int(np.bincount(self._meters[len(self._meters) // 2:]).argmax())
        return res


class OfflineBeatTracker(_BarPointer):
    """Whole-file beat, downbeat and meter tracker: Viterbi decoding of the bar pointer.

    ``activation="default"`` is the shipped *look-ahead* activation
    (``beat_activation_offline.npz``: the same features over frames 0.5 s either side),
    which measures better offline than the causal one; pass a causal
    :class:`~livedance.audio.activation.BeatActivation` (or its path) to decode exactly the
    online tracker's evidence.  Not a streaming stage: :meth:`process` (or its other name
    :meth:`track`, as the online tracker's) takes the whole signal.

    Attributes
    ----------
    log_prob_ : float
        Log-probability of the decoded path of the last signal (nats).
    """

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

    def track(self, y: np.ndarray) -> BeatResult:
        """The same as :meth:`process` (the name the online tracker's whole-signal result has
        too)."""
        return self.process(y)

    def process_frames(self, F: np.ndarray) -> BeatResult:
        """Decode whole-signal onset frames ``(n, n_features)`` of :attr:`onset` (what
        :meth:`process` does after the front end)."""
        self._reset_observations()
        if len(F) == 0:
            return BeatResult.from_beats(np.zeros(0), np.zeros(0, int), F[:, :3], self.fps_)
        lk = self._likelihoods(F, whole=True)
        ao = self.act_obs_
        bar = ao.bar_factors(F) if ao is not None and ao.bar is not None else None
        F = F[:, :3]
        path = self._viterbi(lk, bar)
        sp = self.space_
        # the same activity gate as online: a 1 s exponential mean of the flux
        a = 1.0 / self.fps_
        act = lfilter([a], [1.0, -(1.0 - a)], F[:, 0].astype(np.float64))
        starts = np.nonzero((sp.pos[path] == 0) & (act > self.activity_threshold))[0]
        beats = starts / self.fps_ + self.offset_
        bib = sp.beat[path[starts]] + 1
        res = BeatResult.from_beats(beats, bib, F, self.fps_)
        if len(starts):
            res.meter = int(np.bincount(sp.meter[path[starts]]).argmax())  # the decoded meter
        return res

    def _viterbi(self, lk: np.ndarray, bar: np.ndarray | None) -> np.ndarray:
        """The most probable state path ``(n,)`` given the observation ratios ``lk``
        ``(n, 4)`` and the bar-line factors ``bar`` ``(n, n_meters)``; sets ``log_prob_``."""
        sp, tm = self.space_, self.transition_
        n = len(lk)
        back = np.zeros((max(n - 1, 0),) + tm.first_all.shape, dtype=np.int16)
        d = self.init_.copy()
        logp = 0.0
        for i in range(n):
            if i > 0:
                d, back[i - 1] = tm.viterbi_step(d)
            self.obs_.apply(d, lk[i])
            if bar is not None:
                for j, idx in enumerate(self.act_obs_.bar_idx):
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
        slot[tm.first_all.ravel()] = np.arange(tm.first_all.size)
        K = tm.first_all.shape[1]
        path = np.empty(n, dtype=np.int64)
        s = int(np.argmax(d))
        path[-1] = s
        for i in range(n - 1, 0, -1):
            if sp.pos[s] > 0:
                s -= 1
            else:
                r, k = divmod(int(slot[s]), K)
                s = int(tm.last_all[tm.src[r], back[i - 1][r, k]])
            path[i - 1] = s
        return path
