"""Frame-level music features of thesis §3.3: MFCC (§3.3.1) and CSCC (§3.3.2).

Both are streaming stages (:class:`~livedance.stream.Stage`, madmom's habit):
:meth:`~FrameFeatures.process` takes a whole signal, :meth:`~FrameFeatures.process_online` takes
one block and returns the frames completed by it, :meth:`~FrameFeatures.finish` returns the last
frames at the end of the stream and :meth:`~FrameFeatures.reset` starts a new stream.  Feeding a
signal block by block and finishing yields the frames of :meth:`process` (same arithmetic on the
same samples: CSCC bit for bit, MFCC to float32 rounding; the tests hold it to 1e-5 relative).
Online frames come out with a latency of four frames (40 ms at the default hop): Δ² needs ±2
frames of Δ, which needs ±2 frames of the static coefficients.

Frame ``n`` covers samples ``[n*hop, n*hop + win)``; only whole frames are produced.  Its
centre time is :meth:`~FrameFeatures.frame_times`.  Static coefficients are followed by Δ and Δ²
from the ±2 regression (3.12–3.13), with the first and last frame repeated at the edges.
"""

from __future__ import annotations

import numpy as np
import scipy.fft

from livedance.stream import Stage

_LOG_FLOOR = 1e-10  # power floor before the log: silence gives log(1e-10), never -inf
_CHUNK = 256  # frames per FFT batch: bounds memory and stays in cache (fastest measured)


def mel(f: np.ndarray | float) -> np.ndarray:
    """Mel scale of (3.10): ``1125 ln(1 + f/700)``."""
    return 1125.0 * np.log1p(np.asarray(f, dtype=float) / 700.0)


def mel_inv(m: np.ndarray | float) -> np.ndarray:
    """Inverse of :func:`mel` (Hz)."""
    return 700.0 * np.expm1(np.asarray(m, dtype=float) / 1125.0)


def triangular_filters(centres: np.ndarray, lo: float, hi: float, freqs: np.ndarray) -> np.ndarray:
    """Triangular weights ``(n_filters, n_bins)``.

    Filter ``i`` rises from ``edges[i]`` to ``centres[i]`` and falls to ``edges[i+2]``, where
    ``edges = [lo, *centres, hi]``; weights are evaluated at the bin frequencies ``freqs`` (Hz).
    """
    edges = np.concatenate([[lo], centres, [hi]])
    left, mid, right = edges[:-2, None], edges[1:-1, None], edges[2:, None]
    f = freqs[None, :]
    up = (f - left) / np.maximum(mid - left, 1e-12)
    down = (right - f) / np.maximum(right - mid, 1e-12)
    return np.maximum(0.0, np.minimum(up, down))


def regression_deltas(static: np.ndarray, a: int, b: int, first: int, last: int | None):
    """Δ and Δ² (3.12–3.13) of frames ``a..b-1`` from a buffer of static frames.

    ``static`` holds frames ``first .. first+len-1`` (``(len, d)``); ``last`` is the index of
    the final frame of the stream, or ``None`` while more frames may come (then frames up to
    ``b+3`` must be in the buffer).  Indices outside ``[0, last]`` are clamped, i.e. the edge
    frames are repeated.  Returns ``(delta, delta2)``, each ``(b-a, d)``.
    """
    hi = _INT_MAX if last is None else last
    r = _REGRESSION
    m = np.arange(a - 2, b + 2)  # Δ is needed on these (unclamped) positions
    # (np.minimum/np.maximum: np.clip, without its per-call overhead at every live block)
    s_idx = np.minimum(np.maximum(np.minimum(np.maximum(m, 0), hi)[:, None] + r[None, :], 0),
                       hi) - first
    d1_all = _weigh(static[s_idx]) / 10.0  # (b-a+4, d)
    n = np.arange(a, b)
    m_idx = np.minimum(np.maximum(n[:, None] + r[None, :], 0), hi) - (a - 2)
    d2 = _weigh(d1_all[m_idx]) / 10.0
    d1 = d1_all[2:-2]
    return d1, d2


_INT_MAX = np.iinfo(np.int64).max
_REGRESSION = np.arange(-2, 3)  # the regression weights of Δ over 5 frames
_REGRESSION_ROW = _REGRESSION.reshape(1, 5)


def _weigh(S: np.ndarray) -> np.ndarray:
    """``sum_k r[k] S[:, k]`` of ``S (m, 5, d)``: ``np.tensordot(r, S, axes=([0], [1]))``
    done as tensordot does it (the same product, the same bits), without its overhead."""
    m, _, d = S.shape
    return np.dot(_REGRESSION_ROW, S.transpose(1, 0, 2).reshape(5, m * d)).reshape(m, d)


class FrameFeatures(Stage):
    """Shared framing, windowing, FFT and Δ/Δ² machinery of the cepstral features.

    Subclasses set ``win``, ``hop``, ``nfft``, ``preemph`` and implement
    :meth:`_static` mapping a power spectrum ``(n, nfft//2+1)`` to static features ``(n, d)``.
    """

    n_static: int = 0
    preemph: float = 0.0

    def __init__(self, sr: int, win: int, hop: int, nfft: int):
        if sr <= 0:
            raise ValueError(f"sample rate must be positive, got {sr}")
        self.sr = int(sr)
        self.win = int(win)
        self.hop = int(hop)
        self.nfft = int(nfft)
        self.window = np.hamming(self.win).astype(np.float32)  # (3.9), alpha = 0.46
        self.freqs = np.arange(self.nfft // 2 + 1) * self.sr / self.nfft
        self.reset()

    # --- properties -------------------------------------------------------------------------
    @property
    def n_features(self) -> int:
        """Values per frame: static + Δ + Δ²."""
        return 3 * self.n_static

    @property
    def fps(self) -> float:
        """Frames per second."""
        return self.sr / self.hop

    @property
    def latency(self) -> int:
        """Frames of look-ahead the online form waits for before emitting a frame."""
        return 4

    def frame_times(self, n: int | np.ndarray) -> np.ndarray:
        """Centre time (s) of frame(s) ``n``."""
        return (np.asarray(n) * self.hop + self.win / 2.0) / self.sr

    def n_frames(self, n_samples: int) -> int:
        """Number of whole frames in ``n_samples`` samples."""
        return 0 if n_samples < self.win else 1 + (n_samples - self.win) // self.hop

    # --- core ---------------------------------------------------------------------------------
    #: FFT bins ``[lo, hi)`` that :meth:`_static` looks at (subclasses narrow it).
    _bins: tuple[int, int] = (0, None)  # type: ignore[assignment]

    def _static(self, power: np.ndarray) -> np.ndarray:
        """Static features ``(n, n_static)`` of power spectra ``(n, hi - lo)`` (bins ``_bins``)."""
        raise NotImplementedError

    def _emphasise(self, y: np.ndarray, prev: float) -> np.ndarray:
        if not self.preemph:
            return y
        out = np.empty_like(y)
        out[0] = y[0] - self.preemph * prev
        out[1:] = y[1:] - self.preemph * y[:-1]
        return out

    def _static_frames(self, x: np.ndarray, n: int) -> np.ndarray:
        """Static features of the first ``n`` frames of the emphasised signal ``x``."""
        out = np.empty((n, self.n_static), dtype=np.float64)
        for c0 in range(0, n, _CHUNK):
            c1 = min(n, c0 + _CHUNK)
            frames = np.lib.stride_tricks.as_strided(
                x[c0 * self.hop :],
                shape=(c1 - c0, self.win),
                strides=(x.strides[0] * self.hop, x.strides[0]),
                writeable=False,
            )
            spec = scipy.fft.rfft(frames * self.window, n=self.nfft, axis=1)
            spec = spec[:, self._bins[0] : self._bins[1]]
            power = (spec.real**2 + spec.imag**2).astype(np.float64) / self.nfft
            out[c0:c1] = self._static(power)
        return out

    def _assemble(self, static, d1, d2) -> np.ndarray:
        return np.concatenate([static, d1, d2], axis=1).astype(np.float32)

    def process(self, y: np.ndarray) -> np.ndarray:
        """Features of a whole mono signal ``(n_samples,)`` → ``(n_frames, n_features)``."""
        x = self._emphasise(np.ascontiguousarray(y, dtype=np.float32), 0.0)
        n = self.n_frames(len(x))
        if n == 0:
            return np.zeros((0, self.n_features), dtype=np.float32)
        static = self._static_frames(x, n)
        d1, d2 = regression_deltas(static, 0, n, 0, n - 1)
        return self._assemble(static, d1, d2)

    # --- streaming ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the stream: the next block starts a new signal."""
        self._buf = np.zeros(0, dtype=np.float32)  # emphasised samples not yet fully framed
        self._prev = 0.0  # last raw sample, for pre-emphasis across blocks
        self._static_buf = np.zeros((0, self.n_static))  # static frames kept for the deltas
        self._first = 0  # global index of _static_buf[0]
        self._n_static = 0  # static frames computed so far
        self._n_out = 0  # frames emitted so far

    def process_online(self, block: np.ndarray) -> np.ndarray:
        """Feed one block ``(k,)``; return the frames it completes ``(m, n_features)``."""
        block = np.ascontiguousarray(block, dtype=np.float32).ravel()
        if block.size:
            x = self._emphasise(block, self._prev)
            self._prev = float(block[-1])
            self._buf = np.concatenate([self._buf, x])
        n_new = self.n_frames(len(self._buf))
        if n_new:
            st = self._static_frames(self._buf, n_new)
            self._buf = self._buf[n_new * self.hop :]
            self._static_buf = np.concatenate([self._static_buf, st])
            self._n_static += n_new
        return self._emit(self._n_static - 1 - self.latency, None)

    def finish(self) -> np.ndarray:
        """End of stream: return the frames still held back for the look-ahead
        ``(m, n_features)``."""
        out = self._emit(self._n_static - 1, self._n_static - 1)
        return out

    def _emit(self, upto: int, last: int | None) -> np.ndarray:
        a, b = self._n_out, upto + 1
        if b <= a:
            return np.zeros((0, self.n_features), dtype=np.float32)
        d1, d2 = regression_deltas(self._static_buf, a, b, self._first, last)
        static = self._static_buf[a - self._first : b - self._first]
        self._n_out = b
        keep_from = max(0, b - 4)  # frames b-4.. are still needed for later deltas
        drop = keep_from - self._first
        if drop > 0:
            self._static_buf = self._static_buf[drop:]
            self._first = keep_from
        return self._assemble(static, d1, d2)


def _next_pow2(n: int) -> int:
    return 1 << int(np.ceil(np.log2(max(1, n))))


class MFCC(FrameFeatures):
    """Mel-frequency cepstral coefficients exactly as thesis §3.3.1.

    Pre-emphasis ``a = 0.97`` (3.7), 25 ms Hamming windows every 10 ms zero-padded to a power of
    two, power spectrum ``|X|²/nfft``, ``n_filters = 20`` triangular filters equally spaced on
    the mel scale (3.10) from 0 Hz to Nyquist, log filter energies, DCT (3.11) to ``n_ceps = 12``
    coefficients ``C_m = Σ_k cos(m (k − ½) π / N) E_k`` (m = 1..12), then the frame log energy
    ``log Σ|X|²/nfft`` → 13 static values, then Δ and Δ² → 39 per frame.

    Output ``(n_frames, 39)``: columns 0–11 cepstra, 12 log energy, 13–25 Δ, 26–38 Δ².
    """

    def __init__(
        self,
        sr: int = 22050,
        win_s: float = 0.025,
        hop_s: float = 0.010,
        n_filters: int = 20,
        n_ceps: int = 12,
        preemph: float = 0.97,
        fmin: float = 0.0,
        fmax: float | None = None,
    ):
        win = int(win_s * sr + 0.5)
        hop = int(hop_s * sr + 0.5)
        self.n_filters, self.n_ceps, self.preemph = n_filters, n_ceps, preemph
        self.n_static = n_ceps + 1
        super().__init__(sr, win, hop, _next_pow2(win))
        fmax = sr / 2.0 if fmax is None else fmax
        pts = mel_inv(np.linspace(mel(fmin), mel(fmax), n_filters + 2))
        self.filters = triangular_filters(pts[1:-1], pts[0], pts[-1], self.freqs)  # (20, bins)
        m = np.arange(1, n_ceps + 1)[:, None]
        k = np.arange(1, n_filters + 1)[None, :]
        self.dct = np.cos(m * (k - 0.5) * np.pi / n_filters)  # (12, 20), eq. (3.11)

    def _static(self, power: np.ndarray) -> np.ndarray:
        e = np.log(np.maximum(power @ self.filters.T, _LOG_FLOOR))
        ceps = e @ self.dct.T
        energy = np.log(np.maximum(power.sum(axis=1), _LOG_FLOOR))
        return np.concatenate([ceps, energy[:, None]], axis=1)


def semitone_frequencies(octaves=range(4, 9), f0: float = 16.35) -> np.ndarray:
    """Semitone centres ``f = f0 · 2^(n + k/12)`` (3.15), ``(n_octaves, 12)`` Hz, C..B rows."""
    n = np.asarray(list(octaves), dtype=float)[:, None]
    k = np.arange(12)[None, :]
    return f0 * 2.0 ** (n + k / 12.0)


class CSCC(FrameFeatures):
    """Chroma-scale cepstral coefficients as thesis §3.3.2.

    Triangular windows centred on the 60 semitones C4…B8 (3.15), each spanning its neighbour
    semitones, normalised to unit weight so every band measures mean power density; the log
    band energies are averaged over the five octaves ("log-average of the harmonics") → 12
    coefficients, C first, then Δ and Δ² → 36 per frame.

    A semitone at C4 is 15.6 Hz wide, so the window must resolve a few Hz: the default is a
    Hamming window of ``nfft = 2^⌈log2(sr · 0.18)⌉`` samples (186 ms at 44.1 kHz, 5.4 Hz bins),
    with the same 10 ms hop as the MFCCs.  No pre-emphasis (it only tilts the spectrum).
    The sample rate must exceed twice B8 (7.9 kHz), i.e. ``sr ≥ 16 kHz``.
    Output ``(n_frames, 36)``: columns 0–11 chroma C..B, 12–23 Δ, 24–35 Δ².
    """

    def __init__(self, sr: int = 22050, hop_s: float = 0.010, win_s: float = 0.18,
                 octaves=range(4, 9)):
        octs = list(octaves)
        centres = semitone_frequencies(octs)
        if centres.max() * 2 ** (1 / 12) >= sr / 2:
            raise ValueError(
                f"CSCC needs a sample rate above {2 * centres.max() * 2 ** (1 / 12):.0f} Hz "
                f"for octaves {octs[0]}..{octs[-1]}, got {sr}"
            )
        self.n_static = 12
        self.preemph = 0.0
        nfft = _next_pow2(int(win_s * sr))
        super().__init__(sr, nfft, int(hop_s * sr + 0.5), nfft)
        c = centres.ravel()
        step = 2 ** (1 / 12)
        fb = triangular_filters(c, c[0] / step, c[-1] * step, self.freqs)
        fb = fb / np.maximum(fb.sum(axis=1, keepdims=True), 1e-12)
        nz = np.flatnonzero(fb.any(axis=0))
        self._bins = (int(nz[0]), int(nz[-1]) + 1)
        self.filters = fb[:, self._bins[0] : self._bins[1]]  # (60, bins in C4..B8 range)
        self.n_octaves = len(octs)

    def _static(self, power: np.ndarray) -> np.ndarray:
        e = power @ self.filters.T  # (n, 60) band power densities, octave-major
        return np.log(np.maximum(e.reshape(len(e), self.n_octaves, 12).mean(axis=1), _LOG_FLOOR))


def mfcc(y: np.ndarray, sr: int, **kw) -> np.ndarray:
    """Offline MFCC of a whole signal → ``(n_frames, 39)``; see :class:`MFCC`."""
    return MFCC(sr, **kw).process(y)


def cscc(y: np.ndarray, sr: int, **kw) -> np.ndarray:
    """Offline CSCC of a whole signal → ``(n_frames, 36)``; see :class:`CSCC`."""
    return CSCC(sr, **kw).process(y)
