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

The package mirrors madmom's split of the model:

* :mod:`~livedance.audio.beats.state_space` — :class:`BarStateSpace`;
* :mod:`~livedance.audio.beats.transition` — :func:`tempo_transition` and
  :class:`BarTransitionModel` (the forward and Viterbi steps);
* :mod:`~livedance.audio.beats.observation` — :func:`gamma_log_ratio`,
  :class:`ObservationModel` (the Gamma cues) and :class:`ActivationObservationModel` (the
  learned activation);
* :mod:`~livedance.audio.beats.results` — :class:`BeatEvent`, :class:`BeatReport`,
  :class:`BeatResult`;
* :mod:`~livedance.audio.beats.processors` — :class:`OnlineBeatTracker` (a
  :class:`~livedance.stream.Stage`: ``process_online(block)``, ``finish()``, ``reset()``,
  ``process(y)`` → beat events; ``track(y)`` → :class:`BeatResult`) and
  :class:`OfflineBeatTracker` (``process(y)`` / ``track(y)`` → :class:`BeatResult`).
"""

from livedance.audio.beats.observation import (
    ActivationObservationModel,
    ObservationModel,
    gamma_log_ratio,
)
from livedance.audio.beats.processors import OfflineBeatTracker, OnlineBeatTracker
from livedance.audio.beats.results import BeatEvent, BeatReport, BeatResult
from livedance.audio.beats.state_space import BarStateSpace
from livedance.audio.beats.transition import BarTransitionModel, tempo_transition

__all__ = [
    "ActivationObservationModel",
    "BarStateSpace",
    "BarTransitionModel",
    "BeatEvent",
    "BeatReport",
    "BeatResult",
    "ObservationModel",
    "OfflineBeatTracker",
    "OnlineBeatTracker",
    "gamma_log_ratio",
    "tempo_transition",
]
