"""Onset-strength features for beat and bar tracking (streaming, strictly causal).

:class:`OnsetFeatures` turns audio at any rate into three onset cues per frame at ``fps`` (50)
frames/s, computed on a log-magnitude, log-frequency spectrogram (12 bands/octave, 30 Hz–10 kHz,
46 ms Hann window at 22.05 kHz):

0. ``flux`` — broadband SuperFlux: half-wave rectified increase of each band over a
   frequency-max-filtered previous frame (suppresses vibrato), summed over bands;
1. ``low`` — the same flux over the bands below 250 Hz (kick drum and bass note onsets, the
   commonest cue to the first beat of a bar);
2. ``harm`` — harmonic change, lagged: cosine distance (``(1 - cos) / 2``, in [0, 1]) between
   the mean-centred chroma profiles of the last ``harm_window`` frames and of the
   ``harm_window`` frames before them.  It peaks
   ``harm_window`` frames *after* a chord change; the tracker accounts for that lag.

Frame ``n`` is centred on ``n / fps`` seconds (the signal is preceded by half a window of
zeros), and is produced as soon as the block holding its last sample arrives, so nothing uses
audio later than the block.  :class:`OnsetFeatures` is a :class:`~livedance.stream.Stage`:
:meth:`~OnsetFeatures.process` (whole signal) and :meth:`~OnsetFeatures.process_online`
(block by block) then :meth:`~OnsetFeatures.finish` (the resampler's tail) give the same
frames whatever the block size: input is resampled by one ``soxr`` stream (chunking-invariant,
bit for bit) and frames are computed by the same arithmetic, in FFT batches whose size
follows the blocks, so equal up to float32 rounding (at most 4e-6 on the flux, measured).

With ``bands=True`` every frame also carries its log-magnitude band spectrum (columns ``3:``,
``log10(1 + 1000 |X|)`` per band of :attr:`OnsetFeatures.band_hz`), the input of the learned
beat activation (:mod:`livedance.audio.activation`).
"""

from __future__ import annotations

import numpy as np
import soxr

from livedance.audio.features import triangular_filters
from livedance.stream import Stage

ANALYSIS_SR = 22050
_CHUNK = 512  # frames per FFT batch


def log_filterbank(
    sr: int, nfft: int, bands_per_octave: int = 12, fmin: float = 30.0, fmax: float = 10000.0
) -> tuple[np.ndarray, np.ndarray]:
    """Triangular log-frequency filters ``(n_bands, nfft//2+1)`` and their centres (Hz).

    Centres are spaced ``bands_per_octave`` per octave and snapped to FFT bins; bands that
    would share a bin are merged, so every band covers at least one bin.  Each filter sums to 1.
    """
    freqs = np.fft.rfftfreq(nfft, 1.0 / sr)
    n_oct = np.log2(fmax / fmin)
    centres = fmin * 2.0 ** (np.arange(int(n_oct * bands_per_octave) + 1) / bands_per_octave)
    bins = np.unique(np.round(centres * nfft / sr).astype(int))
    bins = bins[(bins > 0) & (bins < len(freqs) - 1)]
    cf = freqs[bins]
    lo = freqs[max(bins[0] - 1, 0)]
    hi = freqs[min(bins[-1] + 1, len(freqs) - 1)]
    fb = triangular_filters(cf, lo, hi, freqs)
    # a band whose neighbours are adjacent bins may evaluate to a single peak at its centre
    fb[np.arange(len(bins)), bins] = 1.0
    fb /= fb.sum(axis=1, keepdims=True)
    return fb, cf


def chroma_matrix(sr: int, nfft: int, fmin: float = 130.0, fmax: float = 2100.0) -> np.ndarray:
    """Pitch-class weights ``(12, nfft//2+1)``: each bin in ``[fmin, fmax]`` to its class."""
    freqs = np.fft.rfftfreq(nfft, 1.0 / sr)
    m = np.zeros((12, len(freqs)))
    ok = (freqs >= fmin) & (freqs <= fmax)
    pc = np.round(12 * np.log2(freqs[ok] / 440.0)).astype(int) % 12
    m[pc, np.nonzero(ok)[0]] = 1.0
    return m


class OnsetFeatures(Stage):
    """Streaming onset cues ``(n_frames, 3)`` = (flux, low-band flux, lagged harmonic change),
    followed by the ``n_bands`` log band magnitudes if ``bands`` (``(n_frames, 3 + n_bands)``).

    Parameters
    ----------
    sr : int
        Rate of the audio fed in (Hz); resampled internally to 22050 Hz.
    fps : float
        Frames per second (hop = 22050 / fps samples).
    win : int
        Analysis window in samples at 22050 Hz (1024 = 46 ms).
    low_hz : float
        Upper edge of the low band (Hz).
    harm_window : int
        Frames averaged on each side of the harmonic-change comparison.
    log_mul : float
        Magnitude scale inside ``log10(1 + log_mul |X|)``.
    bands : bool
        Also return the log band spectrum of every frame.
    """

    n_cues = 3

    def __init__(
        self,
        sr: int = ANALYSIS_SR,
        fps: float = 50.0,
        win: int = 1024,
        low_hz: float = 250.0,
        harm_window: int = 12,
        log_mul: float = 1000.0,
        bands: bool = False,
    ):
        if sr <= 0:
            raise ValueError(f"sample rate must be positive, got {sr}")
        self.sr_in = int(sr)
        self.sr = ANALYSIS_SR
        self.hop = int(round(self.sr / fps))
        self.fps = self.sr / self.hop
        self.win = int(win)
        self.nfft = int(win)
        self.log_mul = float(log_mul)
        self.harm_window = int(harm_window)
        self.window = np.hanning(self.win + 2)[1:-1].astype(np.float32)
        fb, cf = log_filterbank(self.sr, self.nfft)
        self.fb = fb.T.astype(np.float32)  # (bins, bands)
        self.band_hz = cf
        self.n_bands = len(cf)
        self.bands = bool(bands)
        self.n_features = self.n_cues + (self.n_bands if self.bands else 0)
        self.low_mask = cf < low_hz
        self.chroma = (chroma_matrix(self.sr, self.nfft).T).astype(np.float32)  # (bins, 12)
        self._fb_chroma = np.ascontiguousarray(np.concatenate([self.fb, self.chroma], axis=1))
        self._win_idx = np.arange(self.win)
        # sample offsets of the frames of one FFT batch, relative to its first sample
        self._batch_idx = (np.arange(_CHUNK) * self.hop)[:, None] + self._win_idx[None, :]
        self._empty = np.zeros((0, self.n_features), dtype=np.float32)
        self.reset()

    # ------------------------------------------------------------------ streaming state
    def reset(self) -> None:
        """Start a new stream."""
        self._rs = None
        if self.sr_in != self.sr:
            self._rs = soxr.ResampleStream(self.sr_in, self.sr, 1, dtype="float32", quality="HQ")
        self._buf = np.zeros(self.win // 2, dtype=np.float32)  # half a window of leading zeros
        self._buf_start = 0  # index (in padded samples) of _buf[0]
        self._n_frames = 0
        self._prev_spec: np.ndarray | None = None  # last log spectrum (bands,)
        w = self.harm_window
        # chroma history (the last 2w frames) followed by room for one batch of new frames,
        # and its sliding-window view (made once: the buffer is reused in place)
        self._chroma_buf = np.zeros((2 * w + _CHUNK, 12), dtype=np.float64)
        self._chroma_win = np.lib.stride_tricks.sliding_window_view(self._chroma_buf, w, axis=0)

    def frame_times(self, n: int, first: int = 0) -> np.ndarray:
        """Centre times (s) of frames ``first .. first+n-1``."""
        return (first + np.arange(n)) / self.fps

    @property
    def frames_done(self) -> int:
        return self._n_frames

    def process_online(self, block: np.ndarray) -> np.ndarray:
        """Feed the next block of samples ``(k,)`` (mono float at ``sr``); return the frames it
        completes, ``(m, n_features)``."""
        return self._feed(block, last=False)

    def finish(self) -> np.ndarray:
        """End of stream: the frames the resampler's tail completes, ``(m, n_features)``
        (none without resampling)."""
        return self._feed(np.zeros(0, dtype=np.float32), last=True)

    def process(self, y: np.ndarray) -> np.ndarray:
        """Whole signal ``(n,)`` → ``(n_frames, n_features)``; equals :meth:`process_online`
        on any blocking followed by :meth:`finish`."""
        self.reset()
        out = self._feed(y, last=True)
        self.reset()
        return out

    def _feed(self, block: np.ndarray, last: bool) -> np.ndarray:
        """The frames completed by ``block`` (``last``: the stream ends with it)."""
        x = np.asarray(block, dtype=np.float32).reshape(-1)
        if self._rs is not None:
            x = self._rs.resample_chunk(x, last=last)
        if x.size:
            self._buf = np.concatenate([self._buf, x])
        n_avail = (len(self._buf) + self._buf_start - self.win) // self.hop + 1
        n_new = max(0, n_avail - self._n_frames)
        if n_new == 0:
            return self._empty[:0]
        if n_new <= _CHUNK:
            out = self._frames(self._n_frames, self._n_frames + n_new)
            self._n_frames += n_new
            keep_from = self._n_frames * self.hop - self._buf_start
            self._buf = self._buf[keep_from:]
            self._buf_start += keep_from
            return out
        out = []
        for c0 in range(0, n_new, _CHUNK):
            c1 = min(n_new, c0 + _CHUNK)
            out.append(self._frames(self._n_frames + c0, self._n_frames + c1))
        self._n_frames += n_new
        keep_from = self._n_frames * self.hop - self._buf_start
        self._buf = self._buf[keep_from:]
        self._buf_start += keep_from
        return np.concatenate(out)

    # ------------------------------------------------------------------ arithmetic
    def _frames(self, a: int, b: int) -> np.ndarray:
        """Features of frames ``a..b-1`` (``b - a <= 512``; samples must be in the buffer)."""
        s0 = a * self.hop - self._buf_start
        n = b - a
        if n == 1:
            frames = (self._buf[s0:s0 + self.win] * self.window)[None, :]
        else:
            frames = self._buf[self._batch_idx[:n] + s0] * self.window[None, :]
        mag = np.abs(np.fft.rfft(frames, n=self.nfft, axis=1)).astype(np.float32)
        both = mag @ self._fb_chroma
        nb = self.fb.shape[1]
        spec = np.log10(1.0 + self.log_mul * both[:, :nb])  # (n, bands)
        prev = np.empty_like(spec)
        prev[1:] = spec[:-1]
        # the stream starts from silence (the zero padding): an onset at t = 0 is an onset
        prev[0] = 0.0 if self._prev_spec is None else self._prev_spec
        self._prev_spec = spec[-1].copy()
        # SuperFlux reference: maximum over 3 neighbouring bands of the previous frame
        ref = prev.copy()
        np.maximum(ref[:, 1:], prev[:, :-1], out=ref[:, 1:])
        np.maximum(ref[:, :-1], prev[:, 1:], out=ref[:, :-1])
        d = spec - ref
        np.maximum(d, 0.0, out=d)
        out = np.empty((n, self.n_features), dtype=np.float32)
        out[:, 0] = d.sum(axis=1)
        out[:, 1] = d[:, self.low_mask].sum(axis=1)
        c = np.sqrt(both[:, nb:].astype(np.float64))  # root-compressed chroma energy
        c /= np.maximum(c.sum(axis=1, keepdims=True), 1e-6)  # pitch-class profile per frame
        out[:, 2] = self._harmonic_change(c)
        if self.bands:
            out[:, 3:] = spec
        return out

    def _harmonic_change(self, chroma: np.ndarray) -> np.ndarray:
        """Lagged chroma novelty for new chroma frames ``(n, 12)``, ``n <= 512`` (uses the
        stream's history)."""
        w = self.harm_window
        n = len(chroma)
        hist = self._chroma_buf
        hist[2 * w : 2 * w + n] = chroma
        # each window is summed on its own (the same arithmetic whatever the blocking)
        win = self._chroma_win  # (len-w+1, 12, w) over the history then the new frames
        recent = win[w + 1 : w + 1 + n].sum(axis=2)  # frames j-w+1 .. j
        before = win[1 : n + 1].sum(axis=2)  # frames j-2w+1 .. j-w
        hist[: 2 * w] = hist[n : n + 2 * w].copy()
        # centre the profiles (remove the flat part every sound shares) before comparing
        # (sum / 12 is what ndarray.mean computes, without its Python wrapper)
        recent -= recent.sum(axis=1, keepdims=True) / 12
        before -= before.sum(axis=1, keepdims=True) / 12
        num = (recent * before).sum(axis=1)
        den = np.sqrt((recent * recent).sum(axis=1) * (before * before).sum(axis=1))
        sim = np.where(den > 1e-9, num / np.maximum(den, 1e-12), 1.0)
        d = 0.5 * (1.0 - sim)
        return np.minimum(np.maximum(d, 0.0, out=d), 1.0, out=d)  # clipped to [0, 1]
