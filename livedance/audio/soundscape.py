"""Sounds that are not music with a beat, made here: speech, applause, room noise, a tone.

The music gate (:mod:`livedance.audio.musicgate`) is tested and measured on signals the
package makes itself, next to the music of :mod:`livedance.audio.synth` and the shared clips:

* :func:`speech` — synthetic speech from espeak-ng (a Debian package: ``apt-get install
  espeak-ng``), any voice and rate, sentences of an announcer with pauses between them;
* :func:`applause` — trains of short band-passed noise claps at random (Poisson) times;
* :func:`pink_noise` — 1/f room noise at a given RMS level (dBFS);
* :func:`tone` — a steady sine;
* :func:`mix` — two signals at a given level difference (dB, RMS).

Every signal is mono float32 at ``sr`` (22050 Hz by default) and reproducible from its seed.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import soundfile as sf
import soxr
from scipy.signal import butter, sosfilt

from livedance.errors import LivedanceError

__all__ = ["SENTENCES", "VOICES", "applause", "mix", "pink_noise", "rms_db", "speech", "tone"]

SR = 22050

#: espeak-ng voices the tests and benchmarks use (language, and ``+f3``/``+m3`` variants)
VOICES = ("en-us", "en-gb+f3", "de+m3", "fr+f2", "es", "it+m7")

#: what an announcer says between the dances
SENTENCES = (
    "Ladies and gentlemen, welcome to the ballroom.",
    "The next dance will begin in a few minutes, so please take your seats.",
    "Our couples have travelled a long way to be with us tonight.",
    "Thank you all for coming, and a special thanks to the orchestra.",
    "Please remember that the bar closes at midnight.",
    "After the break we will announce the winners of the first round.",
    "Would the owner of a blue car parked by the entrance please move it.",
    "It is my pleasure to introduce the judges of this evening's competition.",
)


def rms_db(y: np.ndarray) -> float:
    """RMS level of ``y`` in dB re full scale (``-inf`` for silence)."""
    r = float(np.sqrt(np.mean(np.square(np.asarray(y, dtype=np.float64))))) if len(y) else 0.0
    return 20.0 * np.log10(r) if r > 0 else -np.inf


def _scale_to(y: np.ndarray, dbfs: float) -> np.ndarray:
    return (y * 10.0 ** ((dbfs - rms_db(y)) / 20.0)).astype(np.float32)


def speech(duration: float = 20.0, voice: str = "en-us", rate: int = 160, pitch: int = 50,
           pause: float = 0.4, dbfs: float = -20.0, seed: int = 0, sr: int = SR) -> np.ndarray:
    """Synthetic speech from espeak-ng: announcer sentences in random order, ``pause`` s apart.

    Parameters
    ----------
    duration : float
        Length in s (sentences are added until it is reached, then cut).
    voice, rate, pitch : str, int, int
        espeak-ng voice (``-v``), words per minute (``-s``), pitch 0–99 (``-p``).
    pause : float
        Silence between sentences, s.
    dbfs : float
        RMS level of the result (dB re full scale).

    Returns
    -------
    y : ndarray, shape (round(duration * sr),), float32
    """
    exe = shutil.which("espeak-ng")
    if exe is None:
        raise LivedanceError("espeak-ng: not installed (Debian/Ubuntu: apt-get install espeak-ng)")
    rng = np.random.default_rng(seed)
    n = int(round(duration * sr))
    parts, total = [], 0
    gap = np.zeros(int(round(pause * sr)), dtype=np.float32)
    with tempfile.TemporaryDirectory(prefix="livedance_speech_") as tmp:
        wav = Path(tmp) / "s.wav"
        while total < n:
            text = " ".join(rng.permutation(SENTENCES)[:3])
            r = subprocess.run([exe, "-v", voice, "-s", str(int(rate)), "-p", str(int(pitch)),
                                "-w", str(wav), text], capture_output=True, text=True)
            if r.returncode != 0 or not wav.exists():
                msg = (r.stderr or "no output").strip().splitlines()[-1]
                raise LivedanceError(f"espeak-ng: voice {voice!r}: {msg}")
            y, s = sf.read(wav, dtype="float32", always_2d=True)
            y = y.mean(axis=1)
            if s != sr:
                y = soxr.resample(y, s, sr)
            parts += [y, gap]
            total += len(y) + len(gap)
    y = np.concatenate(parts)[:n]
    return _scale_to(y, dbfs)


def applause(duration: float = 20.0, claps_per_second: float = 12.0, dbfs: float = -20.0,
             seed: int = 0, sr: int = SR) -> np.ndarray:
    """Applause-like noise: short band-passed noise claps at random (Poisson) times.

    Each clap is 2–12 ms of white noise with an exponential decay, band-passed around a random
    centre of 600–3000 Hz (an octave wide), at a random level over 15 dB; the claps of a crowd
    overlap into a roar as ``claps_per_second`` grows.

    Returns
    -------
    y : ndarray, shape (round(duration * sr),), float32
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration * sr))
    y = np.zeros(n + sr // 10, dtype=np.float64)
    k = rng.poisson(claps_per_second * duration)
    times = np.sort(rng.uniform(0.0, duration, k))
    # a few band-pass filters, each clap takes one (filtering each clap alone is slow)
    centres = np.geomspace(600.0, 3000.0, 6)
    sos = [butter(2, [c / np.sqrt(2), c * np.sqrt(2)], "bandpass", fs=sr, output="sos")
           for c in centres]
    which = rng.integers(0, len(centres), k)
    for j, s in enumerate(sos):
        buf = np.zeros_like(y)
        for t in times[which == j]:
            tau = rng.uniform(0.002, 0.012)
            m = int(5 * tau * sr)
            i = int(t * sr)
            env = np.exp(-np.arange(m) / (tau * sr)) * 10.0 ** (rng.uniform(-15.0, 0.0) / 20.0)
            buf[i:i + m] += rng.standard_normal(m) * env
        y += sosfilt(s, buf)
    return _scale_to(y[:n], dbfs)


def pink_noise(duration: float = 20.0, dbfs: float = -40.0, seed: int = 0,
               sr: int = SR) -> np.ndarray:
    """Pink (1/f power) noise at an RMS level of ``dbfs``: white noise shaped in frequency.

    Returns
    -------
    y : ndarray, shape (round(duration * sr),), float32
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration * sr))
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1.0 / sr)
    spec /= np.sqrt(np.maximum(f, 20.0))  # 1/f power above 20 Hz, flat below
    return _scale_to(np.fft.irfft(spec, n), dbfs)


def tone(duration: float = 20.0, freq: float = 440.0, dbfs: float = -12.0,
         sr: int = SR) -> np.ndarray:
    """A steady sine of ``freq`` Hz at an RMS level of ``dbfs`` (10 ms fade in and out).

    Returns
    -------
    y : ndarray, shape (round(duration * sr),), float32
    """
    n = int(round(duration * sr))
    y = np.sin(2 * np.pi * freq * np.arange(n) / sr)
    fade = min(n // 2, int(0.01 * sr))
    if fade:
        ramp = np.linspace(0.0, 1.0, fade)
        y[:fade] *= ramp
        y[n - fade:] *= ramp[::-1]
    return (y * 10.0 ** (dbfs / 20.0) * np.sqrt(2.0)).astype(np.float32)


def mix(a: np.ndarray, b: np.ndarray, db: float) -> np.ndarray:
    """``a`` plus ``b`` scaled so that ``a`` is ``db`` dB louder (RMS over ``a``'s length,
    ``b`` cut or padded with zeros to it).

    Returns
    -------
    y : ndarray, shape (len(a),), float32
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)[:len(a)]
    b = np.pad(b, (0, len(a) - len(b)))
    ra, rb = rms_db(a), rms_db(b)
    if not np.isfinite(rb):
        return a.astype(np.float32)
    return (a + b * 10.0 ** ((ra - db - rb) / 20.0)).astype(np.float32)
