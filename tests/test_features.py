"""MFCC and CSCC (thesis §3.3.1–3.3.2): reference check, chroma properties, online = offline."""

from __future__ import annotations

import numpy as np
import pytest

from livedance.audio.features import CSCC, MFCC, semitone_frequencies
from livedance.audio.synth import make_tune
from livedance.stream import check_streaming

SR = 22050


def _signal(seconds=3.0, sr=SR, seed=0):
    """Music-like test signal: the synthetic tune plus a little noise."""
    y = make_tune(bpm=128, meter=4, bars=4, sr=sr, seed=seed).y[: int(seconds * sr)]
    return (y + 0.01 * np.random.default_rng(seed).standard_normal(len(y))).astype(np.float32)


def _reference_mfcc(y, sr):
    """MFCC assembled from independent parts configured like the thesis (HTK style).

    librosa: pre-emphasis, framing, HTK mel filterbank (unnormalised triangles);
    scipy: symmetric Hamming window and DCT-II; python_speech_features: the ±2 regression deltas.
    """
    import librosa
    import python_speech_features as psf
    import scipy.fft
    import scipy.signal

    win, hop = int(0.025 * sr + 0.5), int(0.010 * sr + 0.5)
    nfft = 1 << int(np.ceil(np.log2(win)))
    x = librosa.effects.preemphasis(y.astype(np.float64), coef=0.97, zi=0.0)
    frames = librosa.util.frame(x, frame_length=win, hop_length=hop, axis=0)
    w = scipy.signal.get_window("hamming", win, fftbins=False)
    power = np.abs(np.fft.rfft(frames * w, n=nfft, axis=1)) ** 2 / nfft
    fb = librosa.filters.mel(sr=sr, n_fft=nfft, n_mels=20, fmin=0.0, fmax=sr / 2, htk=True,
                             norm=None)
    logmel = np.log(np.maximum(power @ fb.T, 1e-10))
    ceps = scipy.fft.dct(logmel, type=2, axis=1)[:, 1:13] / 2.0  # eq. (3.11)
    energy = np.log(power.sum(axis=1))
    static = np.concatenate([ceps, energy[:, None]], axis=1)
    d1 = psf.delta(static, 2)
    d2 = psf.delta(d1, 2)
    return np.concatenate([static, d1, d2], axis=1)


@pytest.mark.parametrize("sr", [16000, 22050, 44100])
def test_mfcc_matches_independent_reference(sr):
    y = _signal(2.0, sr=sr)
    ours = MFCC(sr).process(y)
    ref = _reference_mfcc(y, sr)
    assert ours.shape == ref.shape and ours.shape[1] == 39
    # Tolerance: float32 FFT in ours vs float64 in the reference → ≤ 2e-3 absolute on values of
    # order 1–100 (log energies and cepstra); relative to each column's spread ≤ 1e-3.
    err = np.abs(ours - ref)
    assert err.max() < 2e-3, err.max()
    assert (err / (ref.std(axis=0) + 1e-6)).max() < 1e-3


def test_mfcc_layout_and_silence():
    m = MFCC(SR)
    assert m.win == 551 and m.hop == 221 and m.nfft == 1024 and m.n_features == 39
    X = m.process(np.zeros(SR, dtype=np.float32))
    assert np.isfinite(X).all()
    assert np.allclose(X[:, 12], np.log(1e-10)) and np.allclose(X[:, 13:], 0)
    assert m.process(np.zeros(100, dtype=np.float32)).shape == (0, 39)


def _chroma(y, sr=SR):
    return CSCC(sr).process(y)[:, :12].mean(axis=0)


def _harmonic(f0, sr=SR, seconds=1.0):
    t = np.arange(int(seconds * sr)) / sr
    h = np.arange(1, 9)
    h = h[h * f0 < sr / 2 * 0.95]
    return (np.sin(2 * np.pi * f0 * h[:, None] * t[None, :]) / h[:, None]).sum(0).astype(
        np.float32) * 0.2


@pytest.mark.parametrize("octave", [4, 5, 6, 7, 8])
def test_cscc_pure_tone_peaks_at_its_pitch_class(octave):
    freqs = semitone_frequencies([octave])[0]
    t = np.arange(SR) / SR
    for k, f in enumerate(freqs):
        c = _chroma((0.3 * np.sin(2 * np.pi * f * t)).astype(np.float32))
        assert np.argmax(c) == k, (octave, k, np.round(c, 2))


@pytest.mark.parametrize("octave", [4, 5, 6, 7, 8])
def test_cscc_harmonic_complex_peaks_at_its_pitch_class(octave):
    for k, f in enumerate(semitone_frequencies([octave])[0]):
        assert np.argmax(_chroma(_harmonic(f))) == k, (octave, k)


@pytest.mark.parametrize("shift", [1, 3, 5, 7, 11])
def test_cscc_transposition_rolls_the_vector(shift):
    f0 = semitone_frequencies([4])[0][2]  # D4
    c0 = _chroma(_harmonic(f0))
    cs = _chroma(_harmonic(f0 * 2 ** (shift / 12)))
    rolled = np.roll(c0, shift)
    assert np.argmax(cs) == (2 + shift) % 12
    assert np.corrcoef(rolled, cs)[0, 1] > 0.95
    # the levels of the strong pitch classes (within 5 log units of the peak) move with it.
    # Tolerance 1.5 log units: the FFT bins are linear in Hz, so the leakage into the
    # neighbour semitones' overlapping triangles shrinks an octave up (C4 semitones are 15 Hz
    # apart, C5 ones 31 Hz); the valleys are pure leakage and are not compared.
    strong = rolled > rolled.max() - 5
    assert strong.sum() >= 4
    assert np.abs(cs[strong] - cs.max() - (rolled[strong] - rolled.max())).max() < 1.5


def test_cscc_silence_floor():
    X = CSCC(SR).process(np.zeros(SR, dtype=np.float32))
    assert X.shape[1] == 36 and np.isfinite(X).all()
    assert np.allclose(X[:, :12], np.log(1e-10)) and np.allclose(X[:, 12:], 0)


def test_cscc_rejects_low_rate():
    with pytest.raises(ValueError, match="sample rate"):
        CSCC(8000)


@pytest.mark.parametrize("cls", [MFCC, CSCC])
def test_online_equals_offline(cls):
    """Block-by-block frames equal whole-signal frames (tolerance 1e-5 relative)."""

    def close(online, whole):
        return online.shape == whole.shape and (
            np.abs(online - whole).max() <= 1e-5 * np.abs(whole).max())

    y = _signal(1.5)
    same = check_streaming(lambda: cls(SR), y, (64, 512, 1000, 4096, 30000), close)
    # one-sample blocks: keep the Python loop short
    same.update(check_streaming(lambda: cls(SR), y[: SR // 2], (1,), close))
    assert all(same.values()), same


def test_online_latency_is_four_frames():
    ext = MFCC(SR)
    y = _signal(1.0)
    n_frames = ext.n_frames(len(y))
    got = sum(len(ext.process_online(y[i : i + 256])) for i in range(0, len(y), 256))
    assert got == n_frames - ext.latency
    assert len(ext.finish()) == ext.latency
    ext.reset()
    assert ext.process_online(y[:100]).shape == (0, 39)
