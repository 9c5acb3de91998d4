"""Learned, strictly causal beat and downbeat activation (a small numpy MLP).

:class:`BeatActivation` maps the frames of :class:`~livedance.audio.onset.OnsetFeatures`
(``bands=True``: 3 onset cues + 74 log band magnitudes, 50 frames/s) to per-frame probabilities
``(P(beat, not a downbeat), P(downbeat))``, the observation the bar pointer of
:mod:`livedance.audio.beats` consumes the way madmom's DBN does.  Per frame ``t`` the input is

* the log band spectrum grouped into ``n_groups`` bands (means of ``group`` adjacent bands)
  ``S_t``; its positive differences ``max(S_t - S_{t-1}, 0)`` and ``max(S_t - S_{t-3}, 0)``
  (onsets at 20 and 60 ms); ``S_t`` minus its exponential mean over the frames before
  (``context_seconds``, 1.5 s: what is new against the last bar or so: bass notes, chords);
* the three onset cues divided by their exponential mean before the frame (``log1p``);

stacked at the past lags ``lags`` (frames ``t - lag``), so the model sees only the past: online
and offline give the same activation.  A two-hidden-layer ReLU network with a 3-way softmax
(no beat, beat, downbeat) is trained by :meth:`BeatActivation.fit` (Adam, soft targets: the
annotated frame 1, its neighbours ``neighbour_weight``; early stopping on held-out pieces).
Input standardisation is folded into the first layer.  Weights are saved as a small ``.npz``
(no pickle) and validated on load (:meth:`BeatActivation.load`); the package ships
``models/beat_activation.npz`` (causal, lags 0–50 frames: the online and, on request, the
offline tracker), ``models/beat_activation_offline.npz`` (lags −50…50: it looks 1 s ahead,
:meth:`~BeatActivation.predict` only; the offline tracker's default) and
``models/bar_activation.npz`` (causal with ``target_delay=25``: at frame ``t`` it judges
frame ``t - 25`` from 1 s before it to 0.5 s after it; the online tracker's delayed bar-line
evidence, on the same base features as the first, :meth:`~BeatActivation.process_rows_from`),
all rebuilt by ``bench/beats_train.py [--offline | --bar]``.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
from scipy.signal import lfilter

from livedance.errors import LivedanceError, atomic_write_bytes
from livedance.stream import Stage

__all__ = ["BeatActivation", "beat_targets", "default_weights_path"]

FORMAT = "livedance-beat-activation"
VERSION = 2  # 2 added ``target_delay``; version 1 files (no delay) still load
N_CUES = 3
_CH = 4096  # frames per feature chunk (bounded memory on long streams)


def default_weights_path(offline: bool = False, bar: bool = False) -> Path:
    """The shipped weights: ``livedance/audio/models/beat_activation.npz`` (causal, online and
    offline trackers), with ``offline`` ``beat_activation_offline.npz`` (looks ahead too;
    the offline tracker's), with ``bar`` ``bar_activation.npz`` (causal, delayed: the online
    tracker's bar-line evidence)."""
    name = ("bar_activation.npz" if bar else
            "beat_activation_offline.npz" if offline else "beat_activation.npz")
    return Path(__file__).resolve().parent / "models" / name


def beat_targets(n_frames: int, fps: float, beats: np.ndarray, beat_in_bar: np.ndarray,
                 neighbour_weight: float = 0.5) -> np.ndarray:
    """Soft class targets ``(n_frames, 3)`` (none, beat, downbeat) for annotated beats (s).

    The frame nearest each beat gets its class with weight 1, the frames either side
    ``neighbour_weight`` (the rest of their mass stays on "none")."""
    T = np.zeros((n_frames, 3), dtype=np.float32)
    beats = np.asarray(beats, float)
    cls = np.where(np.asarray(beat_in_bar) == 1, 2, 1)
    f = np.round(beats * fps).astype(int)
    for off, w in ((-1, neighbour_weight), (1, neighbour_weight), (0, 1.0)):
        g = f + off
        ok = (g >= 0) & (g < n_frames)
        T[g[ok], cls[ok]] = np.maximum(T[g[ok], cls[ok]], w)
    T[:, 1:] = np.minimum(T[:, 1:], 1.0)
    T[:, 0] = np.maximum(0.0, 1.0 - T[:, 1:].sum(axis=1))
    T /= T.sum(axis=1, keepdims=True)
    return T


class BeatActivation(Stage):
    """Causal per-frame ``(P(beat), P(downbeat))`` from onset frames ``(n, 3 + n_bands)``.

    Hyper-parameters: ``lags`` (past frames stacked), ``group`` (adjacent bands averaged),
    ``context_seconds`` (mean that ``S_t`` is compared against), ``hidden`` (layer sizes),
    ``epochs``, ``batch_size``, ``learning_rate``, ``alpha`` (L2), ``none_keep`` (share of
    all-"none" training frames kept, reweighted so the probabilities stay calibrated),
    ``neighbour_weight``, ``dropout`` (of hidden units while training), ``input_noise``
    (Gaussian, on the standardised inputs while training), ``target_delay`` (frames: the
    output at frame ``t`` is about frame ``t - target_delay``, which the model then sees
    ``target_delay`` frames past while staying causal), ``seed``.  Negative lags look
    ahead (an offline model: :meth:`predict` only).  Fitted: ``weights_`` (list of ``(W, b)``,
    float32, input standardisation folded in), ``n_bands_``, ``fps_``, ``history_``
    (validation loss per epoch).

    Streaming (a :class:`~livedance.stream.Stage`, causal models only): :meth:`reset`,
    :meth:`process_online` (nothing is held back: :meth:`finish` gives nothing), and
    :meth:`process` = :meth:`process_online` over the whole stream.  Whole stream without
    streaming state (also for look-ahead models): :meth:`predict`, equal to the streamed
    activation up to float32 rounding (batches of another size).
    """

    def __init__(self, lags: tuple[int, ...] = (0, 1, 2, 3, 5, 8, 12, 18, 25, 35, 50),
                 group: int = 3, context_seconds: float = 1.5,
                 hidden: tuple[int, ...] = (48, 24), epochs: int = 12, batch_size: int = 256,
                 learning_rate: float = 1e-3, alpha: float = 1e-3, none_keep: float = 0.35,
                 neighbour_weight: float = 0.5, dropout: float = 0.2, input_noise: float = 0.0,
                 target_delay: int = 0, seed: int = 0):
        self.lags = tuple(int(v) for v in lags)
        self.group = int(group)
        self.context_seconds = float(context_seconds)
        self.hidden = tuple(int(v) for v in hidden)
        self.epochs = int(epochs)
        self.batch_size = int(batch_size)
        self.learning_rate = float(learning_rate)
        self.alpha = float(alpha)
        self.none_keep = float(none_keep)
        self.neighbour_weight = float(neighbour_weight)
        self.dropout = float(dropout)
        self.input_noise = float(input_noise)
        self.target_delay = int(target_delay)
        self.seed = int(seed)
        self.weights_: list[tuple[np.ndarray, np.ndarray]] | None = None
        self.n_bands_: int | None = None
        self.fps_: float = 50.0

    # ------------------------------------------------------------------ features
    def _setup(self, n_bands: int, fps: float) -> None:
        self.n_bands_ = int(n_bands)
        self.fps_ = float(fps)
        g = self.group
        n_groups = -(-n_bands // g)
        G = np.zeros((n_bands, n_groups), dtype=np.float32)
        G[np.arange(n_bands), np.arange(n_bands) // g] = 1.0
        G /= G.sum(axis=0, keepdims=True)
        self._G = G
        self.n_groups_ = n_groups
        self.n_base_ = 4 * n_groups + N_CUES
        self._max_lag = max(max(self.lags), 0)
        self._max_future = max(0, -min(self.lags))
        self.causal = self._max_future == 0  # only past frames: streaming is possible
        self._set_history(max(self._max_lag, 3))  # (S_{t-3} for the 60 ms difference)
        self._ema = 1.0 / max(1.0, self.context_seconds * fps)
        self._cue_floor = np.array([0.5, 0.1, 0.02], dtype=np.float64)
        self._x = np.empty((_CH, n_groups + N_CUES), dtype=np.float64)
        self._before = np.empty_like(self._x)
        self.reset()

    def _set_history(self, H: int) -> None:
        """Keep ``H`` rows of base-feature history (at least the largest lag)."""
        self._H = int(H)
        self._lag_idx = self._H - np.asarray(self.lags)
        # gather index of the stacked inputs of the rows of one chunk (rows H.. of the buffer)
        self._stack_idx = np.arange(_CH)[:, None] + self._lag_idx[None, :]
        self._one_idx = -np.asarray(self.lags)  # rows of one frame's lags, relative to it

    def shares_base(self, other: BeatActivation) -> bool:
        """Whether ``other`` computes the same per-frame base features (then
        :meth:`process_rows_from` can reuse its stream instead of computing them again)."""
        return (self.n_bands_ == other.n_bands_ and self.fps_ == other.fps_
                and self.group == other.group and self.context_seconds == other.context_seconds)

    def keep_history(self, lag: int) -> None:
        """Keep base features ``lag`` frames back (for another model's
        :meth:`process_rows_from`); restarts the stream."""
        if lag > self._H:
            self._set_history(lag)
            self.reset()

    @property
    def n_inputs(self) -> int:
        return len(self.lags) * self.n_base_

    def reset(self) -> None:
        """Start a new stream (silence before the first frame)."""
        if self.n_bands_ is None:
            return
        self._mean = np.zeros(self.n_groups_ + N_CUES, dtype=np.float64)  # EMA of (S, cues)
        # base rows: H rows of history, then room for one chunk of new frames; new rows are
        # written from row ``_p`` on, and the last H rows move to the front when it is full
        self._buf = np.zeros((self._H + _CH, self.n_base_), dtype=np.float32)
        self._p = self._H

    def _room(self, n: int) -> int:
        """Make room for ``n <= 4096`` new rows; return the row they start at."""
        H, p = self._H, self._p
        if p + n > H + _CH:
            self._buf[:H] = self._buf[p - H:p]
            self._p = p = H
        return p

    def _push(self, F: np.ndarray) -> None:
        """Base features of onset frames ``(n <= 4096, 3 + n_bands)`` into buffer rows
        ``p .. p+n`` (the rows before them hold the history); advances ``p``."""
        n, ng = len(F), self.n_groups_
        p = self._room(n)
        buf = self._buf
        if n == 1:
            self._push1(F[0], p)
            self._p = p + 1
            return
        new = buf[p:p + n]
        S = new[:, :ng]
        np.matmul(F[:, N_CUES:], self._G, out=S)  # grouped log bands (n, groups)
        np.subtract(S, buf[p - 1:p - 1 + n, :ng], out=new[:, ng:2 * ng])
        np.subtract(S, buf[p - 3:p - 3 + n, :ng], out=new[:, 2 * ng:3 * ng])
        np.maximum(new[:, ng:3 * ng], 0.0, out=new[:, ng:3 * ng])
        # exponential means of (S, cues) over the frames before each frame
        x, before = self._x[:n], self._before[:n]
        x[:, :ng] = S
        x[:, ng:] = F[:, :N_CUES]
        a = self._ema
        b = 1.0 - a
        m = self._mean
        if n <= 8:  # the online case: the recursion itself (lfilter's wrapper costs more)
            for j in range(n):
                before[j] = m
                m = a * x[j] + b * m
        else:
            y = lfilter([a], [1.0, -b], x, axis=0, zi=(b * m)[None, :])[0]
            before[0] = m
            before[1:] = y[:-1]
            m = y[-1].copy()
        self._mean = m
        np.subtract(S, before[:, :ng], out=new[:, 3 * ng:4 * ng])
        c = x[:, ng:] / (before[:, ng:] + self._cue_floor)
        new[:, 4 * ng:] = np.log1p(c, out=c)
        self.last_cues_ = c  # normalised cues of these frames (n, 3), for the tracker
        self._p = p + n

    def _push1(self, f: np.ndarray, p: int) -> None:
        """:meth:`_push` of one frame ``(3 + n_bands,)`` into row ``p``, with as few numpy
        calls as possible (the online case; the same arithmetic)."""
        ng = self.n_groups_
        buf = self._buf
        row = buf[p]
        S = row[:ng]
        np.matmul(f[N_CUES:], self._G, out=S)
        d = row[ng:3 * ng].reshape(2, ng)
        np.subtract(S, buf[p - 1:p - 4:-2, :ng], out=d)  # rows p-1 and p-3
        np.maximum(d, 0.0, out=d)
        m = self._mean
        x = self._x[0]
        x[:ng] = S
        x[ng:] = f[:N_CUES]
        np.subtract(S, m[:ng], out=row[3 * ng:4 * ng], casting="same_kind")
        c = x[ng:] / (m[ng:] + self._cue_floor)
        row[4 * ng:] = np.log1p(c, out=c)
        self.last_cues_ = c[None, :]
        self._mean = self._ema * x + (1.0 - self._ema) * m

    def _check_columns(self, F: np.ndarray) -> np.ndarray:
        F = np.asarray(F, dtype=np.float32)
        if F.ndim != 2 or F.shape[1] != N_CUES + self.n_bands_:
            raise ValueError(f"expected {N_CUES + self.n_bands_} onset columns (bands=True), "
                             f"got shape {F.shape}")
        return F

    def _base(self, F: np.ndarray) -> np.ndarray:
        """Per-frame base features ``(n, n_base_)`` of onset frames (streaming)."""
        F = self._check_columns(F)
        out, cues = [], []
        for s in range(0, len(F), _CH):
            c = F[s:s + _CH]
            self._push(c)
            out.append(self._buf[self._p - len(c):self._p].copy())
            cues.append(self.last_cues_)
        if not out:
            return np.zeros((0, self.n_base_), np.float32)
        self.last_cues_ = np.concatenate(cues)
        return np.concatenate(out)

    def features(self, F: np.ndarray) -> np.ndarray:
        """Stacked causal inputs ``(n, n_inputs)`` for the next onset frames (streaming)."""
        if not self.causal:
            raise ValueError("this activation looks ahead (negative lags): use predict()")
        F = self._check_columns(F)
        n = len(F)
        if n == 1:  # the online case
            self._push(F)
            return self._buf[self._one_idx + (self._p - 1)].reshape(1, -1)
        if n <= 8:  # a few frames (an audio block's): one by one, then one gather
            p = self._room(n)
            cues = []
            for j in range(n):
                self._push1(F[j], p + j)
                cues.append(self.last_cues_)
            self._p = p + n
            self.last_cues_ = np.concatenate(cues)
            return self._buf[self._stack_idx[:n] + (p - self._H)].reshape(n, -1)
        out = []
        cues = []
        for s in range(0, len(F), _CH):
            c = F[s:s + _CH]
            n = len(c)
            self._push(c)
            out.append(self._buf[self._stack_idx[:n] + (self._p - n - self._H)]
                       .reshape(n, -1))
            cues.append(self.last_cues_)
        if len(out) == 1:
            return out[0]
        self.last_cues_ = np.concatenate(cues)
        return np.concatenate(out)

    # ------------------------------------------------------------------ network
    def _logits(self, X: np.ndarray) -> np.ndarray:
        """The network before the softmax: ReLU hidden layers, then the output layer."""
        h = X
        for W, b in self.weights_[:-1]:
            h = h @ W
            h += b
            np.maximum(h, 0.0, out=h)
        W, b = self.weights_[-1]
        z = h @ W
        z += b
        return z

    def _forward(self, X: np.ndarray) -> np.ndarray:
        z = self._logits(X)
        z -= z.max(axis=1, keepdims=True)
        np.exp(z, out=z)
        z /= z.sum(axis=1, keepdims=True)
        return z

    def process_online(self, F: np.ndarray) -> np.ndarray:
        """Next onset frames ``(k, 3 + n_bands)`` → ``(k, 2)`` (P(beat), P(downbeat))."""
        self._check_fitted()
        if len(F) == 0:
            return np.zeros((0, 2), dtype=np.float32)
        return self._forward(self.features(F))[:, 1:]

    def process_rows(self, F: np.ndarray) -> list[tuple[float, float]]:
        """:meth:`process_online` as a list of ``(P(beat), P(downbeat))`` per frame, the
        softmax done on Python floats (cheaper on the one or two frames of an audio block;
        equal to :meth:`process_online` within float32 rounding)."""
        self._check_fitted()
        if len(F) == 0:
            return []
        return self._softmax_rows(self._logits(self.features(F)))

    def process_rows_from(self, other: BeatActivation, n: int) -> list[tuple[float, float]]:
        """:meth:`process_rows` of the ``n`` frames ``other`` has just streamed (its
        :meth:`process_rows` or :meth:`features`), on ``other``'s base features: requires
        :meth:`shares_base` and ``other.keep_history(max(lags))``; causal models only."""
        self._check_fitted()
        if n == 0:
            return []
        p = other._p
        if n == 1:
            X = other._buf[self._one_idx + (p - 1)].reshape(1, -1)
        else:
            X = other._buf[(p - n + np.arange(n))[:, None] - np.asarray(self.lags)[None, :]]
            X = X.reshape(n, -1)
        return self._softmax_rows(self._logits(X))

    @staticmethod
    def _softmax_rows(z: np.ndarray) -> list[tuple[float, float]]:
        exp = math.exp
        out = []
        for z0, z1, z2 in z.tolist():
            m = max(z0, z1, z2)
            e0, e1, e2 = exp(z0 - m), exp(z1 - m), exp(z2 - m)
            s = e0 + e1 + e2
            out.append((e1 / s, e2 / s))
        return out

    def _whole_inputs(self, F: np.ndarray):
        """Stacked inputs of a whole stream, in chunks of up to 4096 frames (a look-ahead
        model sees zeros past the end)."""
        self.reset()
        base = self._base(F)
        self.reset()
        hist = np.concatenate([np.zeros((self._H, self.n_base_), np.float32), base,
                               np.zeros((self._max_future, self.n_base_), np.float32)])
        for s in range(0, len(base), 4096):
            idx = np.arange(s, min(s + 4096, len(base)))[:, None] + self._lag_idx[None, :]
            yield hist[idx].reshape(len(idx), -1)

    def predict(self, F: np.ndarray) -> np.ndarray:
        """Whole stream of onset frames → ``(n, 2)``; for a causal model equal to
        :meth:`process_online` on any split of the frames."""
        self._check_fitted()
        if len(F) == 0:
            return np.zeros((0, 2), dtype=np.float32)
        return np.concatenate([self._forward(X)[:, 1:] for X in self._whole_inputs(F)])

    def _check_fitted(self) -> None:
        if self.weights_ is None:
            raise RuntimeError("BeatActivation is not fitted: call fit() or load()")

    # ------------------------------------------------------------------ training
    def _targets(self, n: int, fps: float, bt: np.ndarray, bib: np.ndarray) -> np.ndarray:
        """Soft targets of frames ``0..n-1``; with ``target_delay`` ``D``, row ``t`` is the
        target of frame ``t - D`` (the first ``D`` rows "none")."""
        T = beat_targets(n, fps, bt, bib, self.neighbour_weight)
        D = self.target_delay
        if D > 0:
            T = np.concatenate([np.tile(np.array([[1.0, 0.0, 0.0]], np.float32), (min(D, n), 1)),
                                T[:max(n - D, 0)]])
        return T

    def _dataset(self, onsets, beats, fps, rng):
        Xs, Ts, Ws = [], [], []
        for F, (bt, bib) in zip(onsets, beats, strict=True):
            X = np.concatenate(list(self._whole_inputs(F)))
            T = self._targets(len(F), fps, bt, bib)
            keep = (T[:, 0] < 1.0) | (rng.random(len(F)) < self.none_keep)
            w = np.where(T[:, 0] < 1.0, 1.0, 1.0 / self.none_keep).astype(np.float32)
            Xs.append(X[keep])
            Ts.append(T[keep])
            Ws.append(w[keep])
        self.reset()
        return np.concatenate(Xs), np.concatenate(Ts), np.concatenate(Ws)

    def fit(self, onsets: list[np.ndarray], beats: list[tuple[np.ndarray, np.ndarray]],
            fps: float = 50.0, n_bands: int | None = None,
            validation: tuple[list[np.ndarray], list[tuple[np.ndarray, np.ndarray]]] | None = None,
            verbose: bool = False) -> BeatActivation:
        """Train on pieces: ``onsets[i]`` onset frames ``(n_i, 3 + n_bands)`` at ``fps`` and
        ``beats[i] = (times_s, beat_in_bar)``.  ``validation`` pieces (same form) pick the best
        epoch (lowest weighted cross-entropy); without them the last epoch is kept."""
        rng = np.random.default_rng(self.seed)
        nb = onsets[0].shape[1] - N_CUES if n_bands is None else n_bands
        self._setup(nb, fps)
        X, T, w = self._dataset(onsets, beats, fps, rng)
        mu = X.mean(axis=0)
        sd = X.std(axis=0) + 1e-3
        X = (X - mu) / sd
        Xv = None
        if validation is not None and len(validation[0]):
            Xv, Tv, wv = self._dataset(validation[0], validation[1], fps, rng)
            Xv = (Xv - mu) / sd
        sizes = [X.shape[1], *self.hidden, 3]
        params = []
        for a, b in zip(sizes[:-1], sizes[1:], strict=True):
            params.append(rng.standard_normal((a, b)).astype(np.float32) * np.sqrt(2.0 / a))
            params.append(np.zeros(b, dtype=np.float32))
        m = [np.zeros_like(p) for p in params]
        v = [np.zeros_like(p) for p in params]
        b1, b2, eps, lr = 0.9, 0.999, 1e-8, self.learning_rate
        step = 0
        best, best_params = np.inf, None
        self.history_ = []
        n = len(X)
        for ep in range(self.epochs):
            order = rng.permutation(n)
            for s in range(0, n, self.batch_size):
                idx = order[s:s + self.batch_size]
                xb = X[idx]
                if self.input_noise > 0:
                    xb = xb + self.input_noise * rng.standard_normal(xb.shape, np.float32)
                grads = _backprop(params, xb, T[idx], w[idx], self.alpha, self.dropout, rng)
                step += 1
                c1 = 1 - b1 ** step
                c2 = 1 - b2 ** step
                for p, g, mi, vi in zip(params, grads, m, v, strict=True):
                    mi *= b1
                    mi += (1 - b1) * g
                    vi *= b2
                    vi += (1 - b2) * g * g
                    p -= lr * (mi / c1) / (np.sqrt(vi / c2) + eps)
            if Xv is not None:
                loss = _loss(params, Xv, Tv, wv)
                self.history_.append(loss)
                if loss < best:
                    best, best_params = loss, [p.copy() for p in params]
                if verbose:
                    print(f"  epoch {ep + 1}: validation loss {loss:.4f}", flush=True)
        if best_params is not None:
            params = best_params
        # fold the standardisation into the first layer
        W0, c0 = params[0], params[1]
        W0f = (W0 / sd[:, None]).astype(np.float32)
        c0f = (c0 - (mu / sd) @ W0).astype(np.float32)
        layers = [(W0f, c0f)] + [(params[i], params[i + 1]) for i in range(2, len(params), 2)]
        self.weights_ = [(np.ascontiguousarray(W, np.float32), np.ascontiguousarray(b, np.float32))
                         for W, b in layers]
        self.reset()
        return self

    def score(self, onsets: list[np.ndarray], beats: list[tuple[np.ndarray, np.ndarray]]) -> float:
        """Mean per-frame log-likelihood of the soft targets (higher is better)."""
        self._check_fitted()
        tot, n = 0.0, 0
        for F, (bt, bib) in zip(onsets, beats, strict=True):
            P = self.predict(F)
            P3 = np.column_stack([1.0 - P.sum(axis=1), P])
            T = self._targets(len(F), self.fps_, bt, bib)
            tot += float((T * np.log(np.maximum(P3, 1e-7))).sum())
            n += len(F)
        return tot / max(n, 1)

    # ------------------------------------------------------------------ files
    def _meta(self) -> dict:
        return {"format": FORMAT, "version": VERSION, "lags": list(self.lags),
                "group": self.group, "context_seconds": self.context_seconds,
                "hidden": list(self.hidden), "n_bands": self.n_bands_, "fps": self.fps_,
                "neighbour_weight": self.neighbour_weight, "target_delay": self.target_delay}

    def save(self, path: str | Path) -> None:
        """Write the fitted weights as ``.npz`` (arrays and a JSON header, no pickle)."""
        self._check_fitted()
        arrays = {"meta": np.array(json.dumps(self._meta()))}
        for i, (W, b) in enumerate(self.weights_):
            arrays[f"W{i}"] = W
            arrays[f"b{i}"] = b
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        atomic_write_bytes(Path(path), buf.getvalue())

    @classmethod
    def load(cls, path: str | Path | None = None) -> BeatActivation:
        """Read weights written by :meth:`save` (default: the shipped ones); any problem
        raises :class:`LivedanceError` naming the file."""
        p = Path(path) if path is not None else default_weights_path()
        try:
            with np.load(p, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except FileNotFoundError:
            raise LivedanceError(f"{p}: no such file (beat activation weights)") from None
        except Exception as exc:  # noqa: BLE001 - any decoding problem is the file's
            raise LivedanceError(f"{p}: not a beat activation weight file "
                                 f"({type(exc).__name__})") from None
        try:
            meta = json.loads(str(arrays["meta"]))
            if meta.get("format") != FORMAT:
                raise ValueError("wrong format tag")
            if int(meta.get("version", -1)) not in (1, VERSION):
                raise ValueError(f"unsupported version {meta.get('version')}")
            obj = cls(lags=tuple(meta["lags"]), group=int(meta["group"]),
                      context_seconds=float(meta["context_seconds"]),
                      hidden=tuple(meta["hidden"]),
                      neighbour_weight=float(meta["neighbour_weight"]),
                      target_delay=int(meta.get("target_delay", 0)))
            if not obj.lags or max(abs(v) for v in obj.lags) > 1000 or obj.group < 1:
                raise ValueError("bad lags or group")
            if not 0 <= obj.target_delay <= 1000:
                raise ValueError("bad target_delay")
            obj._setup(int(meta["n_bands"]), float(meta["fps"]))
            sizes = [obj.n_inputs, *obj.hidden, 3]
            layers = []
            for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
                W, c = arrays[f"W{i}"], arrays[f"b{i}"]
                if W.shape != (a, b) or c.shape != (b,):
                    raise ValueError(f"layer {i} has shape {W.shape}/{c.shape}, "
                                     f"expected {(a, b)}/{(b,)}")
                if not (np.all(np.isfinite(W)) and np.all(np.isfinite(c))):
                    raise ValueError(f"layer {i} has non-finite weights")
                layers.append((np.ascontiguousarray(W, np.float32),
                               np.ascontiguousarray(c, np.float32)))
            if f"W{len(sizes) - 1}" in arrays:
                raise ValueError("more layers than the header says")
        except LivedanceError:
            raise
        except (KeyError, ValueError, TypeError) as exc:
            msg = f"missing {exc}" if isinstance(exc, KeyError) else str(exc)
            raise LivedanceError(f"{p}: bad beat activation weights ({msg})") from None
        obj.weights_ = layers
        return obj


def _forward_train(params, X, dropout=0.0, rng=None):
    hs = [X]
    h = X
    L = len(params) // 2
    for i in range(L - 1):
        h = np.maximum(h @ params[2 * i] + params[2 * i + 1], 0.0)
        if dropout > 0:  # inverted dropout: the kept units are scaled up while training
            h = h * ((rng.random(h.shape) >= dropout) / (1.0 - dropout)).astype(np.float32)
        hs.append(h)
    z = h @ params[-2] + params[-1]
    z -= z.max(axis=1, keepdims=True)
    P = np.exp(z)
    P /= P.sum(axis=1, keepdims=True)
    return hs, P


def _loss(params, X, T, w) -> float:
    tot = 0.0
    for s in range(0, len(X), 8192):
        _, P = _forward_train(params, X[s:s + 8192])
        tot += float(-(w[s:s + 8192, None] * T[s:s + 8192] * np.log(P + 1e-7)).sum())
    return tot / float(w.sum())


def _backprop(params, X, T, w, alpha, dropout=0.0, rng=None):
    hs, P = _forward_train(params, X, dropout, rng)
    g = (P - T) * (w / w.sum())[:, None]
    grads = [None] * len(params)
    L = len(params) // 2
    for i in range(L - 1, -1, -1):
        W = params[2 * i]
        grads[2 * i] = hs[i].T @ g + alpha * W
        grads[2 * i + 1] = g.sum(axis=0)
        if i > 0:
            g = (g @ W.T) * (hs[i] > 0)
    return grads
