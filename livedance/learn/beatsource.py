"""Where the learning code gets the beats of a *new* song (``livedance choreograph``/``render``).

The one function the learning code calls for beats: livedance's own offline tracker
(:class:`livedance.audio.beats.OfflineBeatTracker`, a bar-pointer model decoded by Viterbi over
the whole file).  Training and evaluation never call it: they use the corpus' beats.
"""

from __future__ import annotations

import numpy as np

from livedance.errors import LivedanceError


def track_beats(y: np.ndarray, sr: int, strength: bool = False) -> tuple[np.ndarray, ...]:
    """Beat times ``(n,)`` s and their position in the bar ``(n,)`` (1 = downbeat); with
    ``strength``, also how strongly each beat is heard ``(n,)``: the largest onset flux
    within two frames (40 ms) of it."""
    from livedance.audio.beats import OfflineBeatTracker

    r = OfflineBeatTracker(sr=sr).process(np.asarray(y, dtype=np.float32))
    if len(r.beats) < 4:
        raise LivedanceError("found fewer than 4 beats in the audio (too short or no pulse?)")
    beats, bib = np.asarray(r.beats, dtype=np.float64), np.asarray(r.beat_in_bar, dtype=int)
    if not strength:
        return beats, bib
    flux = np.asarray(r.onset, dtype=np.float64)[:, 0]
    f = np.clip(np.rint(beats * r.fps).astype(int), 0, len(flux) - 1)
    win = np.clip(f[:, None] + np.arange(-2, 3)[None, :], 0, len(flux) - 1)
    return beats, bib, flux[win].max(axis=1)


def halve(beats: np.ndarray, beat_in_bar: np.ndarray, strength: np.ndarray | None
          ) -> tuple[np.ndarray, np.ndarray]:
    """Every other beat of a song tracked at twice its tempo: of the two alternating sets, the
    one heard more strongly (``strength`` per beat; the set of the first tracked downbeat
    without it), with their bar positions halved (the tracker's bar of 4 is 2 of them)."""
    beats, bib = np.asarray(beats), np.asarray(beat_in_bar)
    if strength is not None and len(strength) == len(beats) and np.isfinite(strength).all():
        first = int(np.mean(strength[1::2]) > np.mean(strength[0::2]))
    else:
        db = np.flatnonzero(bib == 1)
        first = int(db[0]) % 2 if len(db) else 0
    return beats[first::2], (bib[first::2] - 1) // 2 + 1


def with_meter(beat_in_bar: np.ndarray, meter: int) -> np.ndarray:
    """Re-count the bar positions with another meter, keeping the first downbeat."""
    bib = np.asarray(beat_in_bar)
    if len(bib) and int(bib.max()) == meter:
        return bib
    db = np.flatnonzero(bib == 1)
    first = int(db[0]) if len(db) else 0
    return ((np.arange(len(bib)) - first) % meter) + 1
