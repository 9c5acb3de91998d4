"""Audio the package makes itself: click tracks and a small dance tune with exact beats.

Used by ``livedance demo`` (nothing is downloaded) and by the tests, which need music whose
beat and bar times are known exactly.  Everything is vectorised numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SynthTrack:
    """A synthetic signal with its ground truth.

    ``y``: mono float32 ``(n,)``; ``sr``: Hz; ``beats``: beat times (s); ``beat_in_bar``: 1-based
    position of each beat in its bar (1 = downbeat); ``meter``: beats per bar.
    """

    y: np.ndarray
    sr: int
    beats: np.ndarray
    beat_in_bar: np.ndarray
    meter: int

    @property
    def downbeats(self) -> np.ndarray:
        return self.beats[self.beat_in_bar == 1]


def _beat_grid(bpm: float | np.ndarray, meter: int, n_beats: int, start: float) -> np.ndarray:
    ibi = 60.0 / np.broadcast_to(np.asarray(bpm, dtype=float), (n_beats,))
    return start + np.concatenate([[0.0], np.cumsum(ibi[:-1])])


def _add_at(y: np.ndarray, sound: np.ndarray, times: np.ndarray, sr: int, gains=None) -> None:
    """Mix ``sound`` into ``y`` at each time (s), vectorised with a scatter-add."""
    starts = np.round(np.asarray(times) * sr).astype(int)
    gains = np.ones(len(starts)) if gains is None else np.asarray(gains, dtype=float)
    idx = starts[:, None] + np.arange(len(sound))[None, :]
    vals = gains[:, None] * sound[None, :]
    ok = (idx >= 0) & (idx < len(y))
    np.add.at(y, idx[ok], vals[ok])


def click_track(
    bpm: float = 120.0,
    meter: int = 4,
    duration: float = 10.0,
    sr: int = 44100,
    start: float = 0.0,
    accent: bool = True,
) -> SynthTrack:
    """A metronome: 1 kHz clicks on beats, 1.5 kHz louder clicks on downbeats."""
    n_beats = max(1, int(np.floor((duration - start) * bpm / 60.0 + 1e-9)))
    beats = _beat_grid(bpm, meter, n_beats, start)
    beats = beats[beats < duration]
    pos = (np.arange(len(beats)) % meter) + 1
    y = np.zeros(int(round(duration * sr)), dtype=np.float64)
    t = np.arange(int(0.03 * sr)) / sr
    env = np.exp(-t / 0.006)
    lo = 0.5 * np.sin(2 * np.pi * 1000 * t) * env
    hi = 0.9 * np.sin(2 * np.pi * 1500 * t) * env
    if accent:
        _add_at(y, hi, beats[pos == 1], sr)
        _add_at(y, lo, beats[pos != 1], sr)
    else:
        _add_at(y, lo, beats, sr)
    return SynthTrack(y.astype(np.float32), sr, beats, pos, meter)


def _tone(freq: float, dur: float, sr: int, harmonics: int = 4, decay: float = 0.4) -> np.ndarray:
    t = np.arange(int(dur * sr)) / sr
    k = np.arange(1, harmonics + 1)[:, None]
    wave = (np.sin(2 * np.pi * freq * k * t[None, :]) / k**1.5).sum(axis=0)
    env = np.minimum(1.0, t / 0.005) * np.exp(-t / decay)
    return wave * env


def make_tune(
    bpm: float | np.ndarray = 120.0,
    meter: int = 4,
    bars: int = 16,
    sr: int = 22050,
    start: float = 0.0,
    seed: int = 0,
    tail: float = 1.0,
) -> SynthTrack:
    """A small dance tune with drums, bass, chords and a melody, and its exact beats.

    ``bpm`` may be a scalar or one value per beat (``bars * meter`` values) for tempo changes.
    ``start`` seconds of silence come first, ``tail`` seconds after the last bar.  Kick on the
    downbeat (and beat 3 in 4/4), snare on the back beats, hi-hat on eighths; a I–V–vi–IV chord
    progression changes every bar, so bar lines are audible in harmony as well as in drums.
    """
    rng = np.random.default_rng(seed)
    n_beats = bars * meter
    beats = _beat_grid(bpm, meter, n_beats, start)
    ibi = np.diff(np.append(beats, beats[-1] + 60.0 / np.atleast_1d(bpm)[-1]))
    pos = (np.arange(n_beats) % meter) + 1
    dur = beats[-1] + ibi[-1] + tail
    y = np.zeros(int(round(dur * sr)), dtype=np.float64)

    t = np.arange(int(0.25 * sr)) / sr
    kick = np.sin(2 * np.pi * (50 + 90 * np.exp(-t / 0.03)) * t) * np.exp(-t / 0.12)
    noise = rng.standard_normal(int(0.2 * sr))
    snare = noise * np.exp(-np.arange(noise.size) / sr / 0.05) * 0.5
    snare += 0.4 * np.sin(2 * np.pi * 190 * np.arange(noise.size) / sr) * np.exp(
        -np.arange(noise.size) / sr / 0.04
    )
    hh = rng.standard_normal(int(0.05 * sr))
    hh = np.diff(hh, prepend=0) * np.exp(-np.arange(hh.size) / sr / 0.01) * 0.15

    kick_beats = (pos == 1) | ((pos == 3) & (meter == 4))
    _add_at(y, kick, beats[kick_beats], sr, gains=np.where(pos[kick_beats] == 1, 1.0, 0.7))
    back = (pos == 2) | (pos == 4) if meter == 4 else (pos != 1)
    _add_at(y, snare, beats[back], sr, gains=np.full(back.sum(), 0.6 if meter == 4 else 0.35))
    eighths = np.concatenate([beats, beats + ibi / 2])
    _add_at(y, hh, eighths, sr)

    # I - V - vi - IV in C major, one chord per bar; root in the bass on every beat.
    prog = [(48, [60, 64, 67]), (43, [59, 62, 67]), (45, [60, 64, 69]), (41, [60, 65, 69])]
    scale = np.array([60, 62, 64, 65, 67, 69, 71, 72])
    for b in range(bars):
        root, chord = prog[b % len(prog)]
        bar_beats = beats[b * meter : (b + 1) * meter]
        bar_len = float(ibi[b * meter : (b + 1) * meter].sum())
        f_root = 440.0 * 2 ** ((root - 69) / 12)
        bass = _tone(f_root, float(ibi[b * meter]) * 0.9, sr, harmonics=3, decay=0.3) * 0.35
        _add_at(y, bass, bar_beats, sr)
        pad = sum(_tone(440.0 * 2 ** ((m - 69) / 12), bar_len, sr, 3, 1.5) for m in chord) * 0.08
        _add_at(y, pad, bar_beats[:1], sr)
        notes = rng.choice(scale, size=meter)
        for i, m in enumerate(notes):
            mel = _tone(440.0 * 2 ** ((m + 12 - 69) / 12), float(ibi[b * meter + i]) * 0.8, sr)
            _add_at(y, mel * 0.12, bar_beats[i : i + 1], sr)
    y /= max(1e-9, np.abs(y).max()) / 0.8
    return SynthTrack(y.astype(np.float32), sr, beats, pos, meter)
