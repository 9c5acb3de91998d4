"""Segmental choreography decoding on the beat/bar lattice and the five scenarios of §6.3.1.

The thesis decodes one figure per measure on the lattice of Fig. 6.3.  Here a figure lasts
2–16 beats, so the lattice nodes are *boundaries*: beat indices on which a figure may start
(bar lines counted from the first figure, and the other in-bar offsets where the training
figures start, e.g. the third beat of a 4/4 bar), from the first to the last beat of the
span.  A segment joins two boundaries whose distance in beats is an allowed figure length.
A path of segments covers the span without gap or overlap: each figure starts where the
previous one ends.  Its score is

    Σ_t  log a(l_{t-1}, l_t)  +  w · log P(F^m_t | h^m_{l_t})  +  log P(n_beats_t | l_t)

with ``log π`` for the first figure and ``w`` the acoustic weight (``w = 1/fps`` turns the
frame log-likelihood sum into nats per second; see :class:`Lattice`).  Scenarios:

- ``best``: the single best path (segmental Viterbi, eqs. 6.10–6.15);
- ``likely``: at every node, a coin flip between the two best partial paths (eq. 6.16);
- ``exchangeable``: walk the best path; replace each figure by a member of its exchangeable
  group drawn by the acoustic scores, then re-decode the rest by Viterbi;
- ``acoustic``: only the measure models (no figure-to-figure transitions, no initial term);
- ``transition``: only the bigram (and length model): a random walk drawn from ``π`` and ``a``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from livedance.data.corpus import beat_time

SCENARIOS = ("best", "likely", "exchangeable", "acoustic", "transition")


@dataclass
class Segment:
    """One decoded figure: ``label``, ``start_beat`` (index into the beats), ``n_beats``."""

    label: str
    start_beat: int
    n_beats: int

    @property
    def end_beat(self) -> int:
        return self.start_beat + self.n_beats


def boundaries(meter: int, start: int, end: int, offsets: set[int],
               origin: int | None = None) -> np.ndarray:
    """Lattice nodes: ``start``, ``end`` and every beat ``b`` in between whose offset
    ``(b - origin) mod meter`` is allowed (0 = a bar line counted from the first figure at
    beat ``origin``, by default ``start``)."""
    origin = start if origin is None else origin
    b = np.arange(start + 1, end)
    keep = np.isin((b - origin) % max(1, meter), list(offsets))
    return np.unique(np.concatenate([[start], b[keep], [end]])).astype(int)


@dataclass
class Lattice:
    """Everything the scenarios need for one song span and one style.

    ``nodes (B,)`` boundary beats; ``pa, pe (P,)`` segment start/end node indices; ``pd (P,)``
    index of the segment length in ``durations``; ``ac (P, N)`` weighted acoustic scores of
    every segment for every figure ``labels[j]``; ``log_trans (N, N)``, ``log_init (N,)``,
    ``log_dur (N, D)`` from the choreography model restricted to the style.
    """

    labels: list[str]
    nodes: np.ndarray
    pa: np.ndarray
    pe: np.ndarray
    pd: np.ndarray
    ac: np.ndarray
    log_trans: np.ndarray
    log_init: np.ndarray
    log_dur: np.ndarray
    durations: np.ndarray

    @property
    def n_labels(self) -> int:
        return len(self.labels)

    # --- reachability -----------------------------------------------------------------
    def end_node(self, start_node: int = 0) -> int:
        """The last node reachable from ``start_node`` (the span end when it can be tiled)."""
        reach = np.zeros(len(self.nodes), dtype=bool)
        reach[start_node] = True
        for e in range(start_node + 1, len(self.nodes)):
            inc = self.pa[self.pe == e]
            reach[e] = bool(reach[inc].any()) if len(inc) else False
        return int(np.flatnonzero(reach).max())

    def _incoming(self):
        if not hasattr(self, "_inc"):
            self._inc = [np.flatnonzero(self.pe == e) for e in range(len(self.nodes))]
        return self._inc

    # --- Viterbi --------------------------------------------------------------------
    def viterbi(self, start_node: int = 0, prev: int | None = None, use_trans: bool = True,
                rng: np.random.Generator | None = None, likely: bool = False
                ) -> list[tuple[int, int, int]]:
        """Best (or likely) path from ``start_node`` to the end.

        ``prev``: label index of the figure before ``start_node`` (its bigram row replaces
        ``π``).  Returns ``[(start node, end node, label index), …]``.
        """
        N = self.n_labels
        B = len(self.nodes)
        end = self.end_node(start_node)
        if end == start_node:
            return []
        if use_trans:
            pre = self.log_init if prev is None else self.log_trans[prev]
            A = np.vstack([self.log_trans, pre[None, :]])  # row N = virtual start label
        else:
            A = np.zeros((N + 1, N))
        phi = np.full((B, N + 1), -np.inf)
        phi[start_node, N] = 0.0
        back_p = np.full((B, N), -1, dtype=int)
        back_i = np.full((B, N), -1, dtype=int)
        inc_all = self._incoming()
        for e in range(start_node + 1, end + 1):
            inc = inc_all[e]
            inc = inc[self.pa[inc] >= start_node]
            if len(inc) == 0:
                continue
            emit = self.ac[inc] + self.log_dur[:, self.pd[inc]].T  # (n_in, N)
            cand = phi[self.pa[inc]][:, :, None] + A[None] + emit[:, None, :]  # (n_in, N+1, N)
            flat = cand.reshape(-1, N)
            if likely and rng is not None and flat.shape[0] > 1:
                top2 = np.argpartition(-flat, 1, axis=0)[:2]  # (2, N) unordered
                v = np.take_along_axis(flat, top2, axis=0)
                order = np.argsort(-v, axis=0)
                top2 = np.take_along_axis(top2, order, axis=0)
                v = np.take_along_axis(v, order, axis=0)
                coin = rng.random(N) < 0.5
                pick = np.where(coin & np.isfinite(v[1]), top2[1], top2[0])
            else:
                pick = np.argmax(flat, axis=0)
            best = flat[pick, np.arange(N)]
            phi[e, :N] = best
            back_p[e] = inc[pick // (N + 1)]
            back_i[e] = pick % (N + 1)
        j = int(np.argmax(phi[end, :N]))
        if not np.isfinite(phi[end, j]):
            return []
        path = []
        e = end
        while True:
            p, i = back_p[e, j], back_i[e, j]
            path.append((int(self.pa[p]), e, j))
            e = int(self.pa[p])
            if i == N:
                break
            j = int(i)
        return path[::-1]

    def viterbi_trigram(self, log_tri: np.ndarray) -> list[tuple[int, int, int]]:
        """Best path under a trigram figure model (token passing with 2-figure histories).

        ``log_tri (N+1, N+1, N)``: ``log P(l_j | l_h, l_i)``, index ``N`` = sentence start
        (``[N, N]`` holds ``π``, ``[N, i]`` the bigram row of the first figure).  Each node
        keeps one token per (previous, current) figure pair: exact Viterbi on the trigram.
        """
        N, B = self.n_labels, len(self.nodes)
        end = self.end_node(0)
        if end == 0:
            return []
        phi = np.full((B, N + 1, N + 1), -np.inf)
        phi[0, N, N] = 0.0
        back_p = np.full((B, N + 1, N), -1, dtype=int)
        back_h = np.full((B, N + 1, N), -1, dtype=int)
        inc_all = self._incoming()
        for e in range(1, end + 1):
            inc = inc_all[e]
            if len(inc) == 0:
                continue
            emit = self.ac[inc] + self.log_dur[:, self.pd[inc]].T  # (n_in, N)
            cand = (phi[self.pa[inc]][:, :, :, None] + log_tri[None]
                    + emit[:, None, None, :])  # (n_in, h, i, j)
            flat = np.moveaxis(cand, 0, 1).reshape(-1, N + 1, N)  # rows: h * n_in + p
            pick = np.argmax(flat, axis=0)  # (i, j)
            phi[e, :, :N] = np.take_along_axis(flat, pick[None], axis=0)[0]
            back_h[e] = pick // len(inc)
            back_p[e] = inc[pick % len(inc)]
        i, j = np.unravel_index(int(np.argmax(phi[end, :, :N])), (N + 1, N))
        if not np.isfinite(phi[end, i, j]):
            return []
        path, e = [], end
        while True:
            p, h = back_p[e, i, j], back_h[e, i, j]
            path.append((int(self.pa[p]), e, int(j)))
            e = int(self.pa[p])
            if i == N:
                break
            i, j = h, i
        return path[::-1]

    def path_score(self, path: list[tuple[int, int, int]]) -> float:
        """Total score of a path under the full model (transitions + weighted acoustic + length)."""
        s, prev = 0.0, None
        for a, e, j in path:
            p = self._pair(a, e)
            s += (self.log_init[j] if prev is None else self.log_trans[prev, j])
            s += self.ac[p, j] + self.log_dur[j, self.pd[p]]
            prev = j
        return float(s)

    def _pair(self, a: int, e: int) -> int:
        inc = self._incoming()[e]
        return int(inc[self.pa[inc] == a][0])

    # --- other scenarios ----------------------------------------------------------------
    def exchangeable(self, groups: np.ndarray, rng: np.random.Generator
                     ) -> list[tuple[int, int, int]]:
        """Exchangeable path; ``groups (N, N)`` bool, ``groups[j, i]`` = l_i ∈ G_j."""
        path = self.viterbi()
        t = 0
        while t < len(path):
            a, e, j = path[t]
            cands = np.flatnonzero(groups[j])
            if len(cands) > 1:
                sc = self.ac[self._pair(a, e), cands]
                w = np.exp(sc - sc.max())
                c = int(rng.choice(cands, p=w / w.sum()))
            else:
                c = j
            rest = self.viterbi(start_node=e, prev=c) if c != j else path[t + 1:]
            path = path[:t] + [(a, e, c)] + rest
            t += 1
        return path

    def transition_walk(self, rng: np.random.Generator, prev: int | None = None
                        ) -> list[tuple[int, int, int]]:
        """Random walk: labels from ``π`` (or the bigram row of ``prev``, the figure before the
        span) then the bigram rows, lengths from the length model."""
        end = self.end_node(0)
        B = len(self.nodes)
        reach = np.zeros(B, dtype=bool)  # can reach `end` from node
        reach[end] = True
        for a in range(end - 1, -1, -1):
            out = self.pe[self.pa == a]
            reach[a] = bool(reach[out[out <= end]].any()) if len(out) else False
        path, node = [], 0
        while node != end:
            logp = self.log_init if prev is None else self.log_trans[prev]
            p = np.exp(logp - logp.max())
            j = int(rng.choice(self.n_labels, p=p / p.sum()))
            outs = np.flatnonzero((self.pa == node) & (self.pe <= end))
            outs = outs[reach[self.pe[outs]]]
            ld = self.log_dur[j, self.pd[outs]]
            q = np.exp(ld - ld.max())
            p_idx = int(rng.choice(outs, p=q / q.sum()))
            path.append((node, int(self.pe[p_idx]), j))
            node, prev = int(self.pe[p_idx]), j
        return path

    def decode(self, scenario: str, rng: np.random.Generator, groups: np.ndarray | None = None
               ) -> list[Segment]:
        """Run one scenario → figures as :class:`Segment` (beats)."""
        if scenario == "best":
            tri = getattr(self, "log_tri", None)
            path = self.viterbi() if tri is None else self.viterbi_trigram(tri)
        elif scenario == "likely":
            path = self.viterbi(rng=rng, likely=True)
        elif scenario == "exchangeable":
            g = np.eye(self.n_labels, dtype=bool) if groups is None else groups
            path = self.exchangeable(g, rng)
        elif scenario == "acoustic":
            path = self.viterbi(use_trans=False)
        elif scenario == "transition":
            path = self.transition_walk(rng)
        else:
            raise ValueError(f"unknown scenario {scenario!r} (choose from {', '.join(SCENARIOS)})")
        return [Segment(self.labels[j], int(self.nodes[a]), int(self.nodes[e] - self.nodes[a]))
                for a, e, j in path]


def beat_frames(beats: np.ndarray, idx: np.ndarray, fps: float) -> np.ndarray:
    """Model-frame index of (possibly past-the-end) beat indices."""
    return np.array([int(round(beat_time(beats, float(i)) * fps)) for i in idx], dtype=int)


def _segments(nodes: np.ndarray, durations: np.ndarray, usable: np.ndarray):
    """Segment start/end node indices and length index of every allowed (usable) length."""
    dur_pos = {int(d): k for k, d in enumerate(durations) if usable[k]}
    pa, pe, pd = [], [], []
    for a in range(len(nodes)):
        for e in range(a + 1, len(nodes)):
            dist = int(nodes[e] - nodes[a])
            if dist > durations.max():
                break
            if dist in dur_pos:
                pa.append(a)
                pe.append(e)
                pd.append(dur_pos[dist])
    return tuple(np.array(v, dtype=int) for v in (pa, pe, pd))


def build_lattice(X: np.ndarray, fps: float, beats: np.ndarray, meter: int,
                  start: int, end: int, offsets: set[int], labels: list[str],
                  measure, choreo, acoustic_weight: float,
                  segments: np.ndarray | None = None, origin: int | None = None,
                  known_frames: int | None = None, frame_offset: int = 0,
                  beat_offset: int = 0) -> Lattice:
    """Lattice for beats ``start..end`` (end exclusive) of a song with features ``X (T, d)``.

    Nodes are :func:`boundaries` with in-bar ``offsets`` counted from beat ``origin`` (default
    ``start``).  ``known_frames``: only the frames before it have been heard (streaming); a
    segment running past it is scored on its heard part (prefix likelihood, any final state),
    one not yet begun scores 0 — ``beats`` may then hold predicted beats past the horizon.
    ``measure``: fitted :class:`~livedance.learn.measure.MeasureModels`; ``choreo``: fitted
    :class:`~livedance.learn.choreo.ChoreographyModel`; ``labels``: the style's figures.
    ``segments``: given boundary beats (the thesis' setting, where the measure segmentation
    is common to analysis and synthesis): then the only segments join consecutive boundaries
    and the length term is dropped (it is not a choice).  ``frame_offset``/``beat_offset``:
    the song index of ``X[0]`` and ``beats[0]`` (a stream keeps only a recent window; every
    node and its frames lie at or after them).
    """
    ci = choreo.index(labels)
    log_dur = choreo.log_dur_[ci]
    if segments is not None:
        nodes = np.asarray(segments, dtype=int)
        dists = np.diff(nodes)
        durations = np.unique(dists)
        pa = np.arange(len(nodes) - 1)
        pe = pa + 1
        pd = np.searchsorted(durations, dists)
        log_dur = np.zeros((len(labels), len(durations)))
    else:
        nodes = boundaries(meter, start, end, offsets, origin)
        durations = choreo.durations_
        pa, pe, pd = _segments(nodes, durations, np.isfinite(log_dur).any(axis=0))
    frames = beat_frames(beats, nodes - beat_offset, fps)
    frames = np.clip(frames, 0, max(frame_offset + len(X), 1))
    N = len(labels)
    ac = np.full((len(pa), N), -np.inf)
    if len(pa):
        starts_nodes = np.unique(pa)
        lens = frames[pe] - frames[pa]
        max_len = int(max(1, lens.max()))
        row = np.searchsorted(starts_nodes, pa)
        ok = lens >= 1
        k = np.clip(lens - 1, 0, max_len - 1)
        if known_frames is None:
            sp = measure.span_scores(X, labels, frames[starts_nodes] - frame_offset,
                                     max_len)  # (S, N, len)
            raw = np.where(ok[:, None], sp[row, :, k], -np.inf)
        else:
            sp, sp_any = measure.span_scores(X[:max(known_frames - frame_offset, 0)], labels,
                                             frames[starts_nodes] - frame_offset, max_len,
                                             any_state=True)
            heard = np.clip(known_frames - frames[pa], 0, lens)
            whole = ok & (heard == lens)
            kh = np.clip(heard - 1, 0, max_len - 1)
            raw = np.where(whole[:, None], sp[row, :, k],
                           np.where((heard > 0)[:, None], sp_any[row, :, kh], 0.0))
            raw = np.where(ok[:, None], raw, -np.inf)
        # a span too short for a model (-inf) is heavily penalised, whatever the weight
        with np.errstate(invalid="ignore"):
            ac = np.where(np.isfinite(raw), raw * acoustic_weight, -1e9)
    T = choreo.log_trans_[np.ix_(ci, ci)]
    T = T - np.logaddexp.reduce(T, axis=1, keepdims=True)
    I = choreo.log_init_[ci]
    I = I - np.logaddexp.reduce(I)
    lat = Lattice(labels, nodes, pa, pe, pd, ac, T, I, log_dur, durations)
    if getattr(choreo, "order", 2) == 3:
        lat.log_tri = choreo.log_trigram(ci, T, I)
    return lat
