"""Where the learning code gets the beats of a *new* song (``livedance choreograph``).

TEMPORARY PLACEHOLDER — REPLACE :func:`track_beats` WITH THE PROJECT'S OWN BEAT TRACKER
(``livedance.audio.beats``, branch ``beats``) WHEN IT LANDS.  This is the only function the
learning code calls for beats; its contract is ``track_beats(y, sr) -> (beat_times (n,) s,
beat_in_bar (n,) int, 1 = downbeat)``.  Until then it uses ``librosa.beat.beat_track`` (librosa
is a test extra, imported lazily) with a simple meter and bar-phase choice from the onset
strength at the beats.  Training and evaluation never call it: they use the corpus' beats.
"""

from __future__ import annotations

import numpy as np

from livedance.errors import LivedanceError


def _meter_and_phase(strength: np.ndarray) -> tuple[int, int]:
    """Pick 3 or 4 beats per bar and the downbeat phase from per-beat onset strengths.

    For each meter, the phase whose beats are strongest on average is the downbeat; the meter
    whose best phase stands out more (max over mean of the phase means) wins.
    """
    best = (4, 0, -np.inf)
    for m in (4, 3):
        if len(strength) < 2 * m:
            continue
        means = np.array([strength[p::m].mean() for p in range(m)])
        contrast = means.max() / max(means.mean(), 1e-9)
        if contrast > best[2] + 1e-3:
            best = (m, int(np.argmax(means)), contrast)
    return best[0], best[1]


def track_beats(y: np.ndarray, sr: int) -> tuple[np.ndarray, np.ndarray]:
    """Beat times (s) and their position in the bar (1 = downbeat) of a mono signal.

    PLACEHOLDER (see the module docstring): librosa's offline tracker + a simple meter choice.
    """
    try:
        import librosa
    except ImportError as exc:  # pragma: no cover - librosa is present in the test extra
        raise LivedanceError("beat tracking needs librosa until livedance's own tracker lands "
                             "(pip install librosa)") from exc
    y = np.asarray(y, dtype=np.float32)
    hop = 512
    env = librosa.onset.onset_strength(y=y, sr=sr, hop_length=hop)
    _, frames = librosa.beat.beat_track(onset_envelope=env, sr=sr, hop_length=hop)
    frames = np.asarray(frames, dtype=int)
    if len(frames) < 4:
        raise LivedanceError("found fewer than 4 beats in the audio (too short or no pulse?)")
    times = librosa.frames_to_time(frames, sr=sr, hop_length=hop)
    strength = env[np.clip(frames, 0, len(env) - 1)]
    meter, phase = _meter_and_phase(strength)
    beat_in_bar = ((np.arange(len(frames)) - phase) % meter) + 1
    return times.astype(np.float64), beat_in_bar.astype(int)


def with_meter(beat_in_bar: np.ndarray, meter: int) -> np.ndarray:
    """Re-count the bar positions with another meter, keeping the first downbeat."""
    bib = np.asarray(beat_in_bar)
    if len(bib) and int(bib.max()) == meter:
        return bib
    db = np.flatnonzero(bib == 1)
    first = int(db[0]) if len(db) else 0
    return ((np.arange(len(bib)) - first) % meter) + 1
