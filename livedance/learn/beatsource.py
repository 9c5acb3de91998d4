"""Where the learning code gets the beats of a *new* song (``livedance choreograph``/``render``).

The one function the learning code calls for beats: livedance's own offline tracker
(:class:`livedance.audio.beats.OfflineBeatTracker`, a bar-pointer model decoded by Viterbi over
the whole file).  Training and evaluation never call it: they use the corpus' beats.
"""

from __future__ import annotations

import numpy as np

from livedance.errors import LivedanceError


def track_beats(y: np.ndarray, sr: int) -> tuple[np.ndarray, np.ndarray]:
    """Beat times ``(n,)`` s and their position in the bar ``(n,)`` (1 = downbeat)."""
    from livedance.audio.beats import OfflineBeatTracker

    r = OfflineBeatTracker(sr=sr).process(np.asarray(y, dtype=np.float32))
    if len(r.beats) < 4:
        raise LivedanceError("found fewer than 4 beats in the audio (too short or no pulse?)")
    return np.asarray(r.beats, dtype=np.float64), np.asarray(r.beat_in_bar, dtype=int)


def with_meter(beat_in_bar: np.ndarray, meter: int) -> np.ndarray:
    """Re-count the bar positions with another meter, keeping the first downbeat."""
    bib = np.asarray(beat_in_bar)
    if len(bib) and int(bib.max()) == meter:
        return bib
    db = np.flatnonzero(bib == 1)
    first = int(db[0]) if len(db) else 0
    return ((np.arange(len(bib)) - first) % meter) + 1
