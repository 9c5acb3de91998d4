"""Where the segments lie and in which order a participant sees the pairs (thesis §6.4.2).

Segments start on a bar line (a downbeat) and end on the bar line nearest ``seconds`` later,
inside the part of the song every condition dances.  They are spread over the songs, never
overlap, and are dealt to the cells of the table (:class:`~livedance.abtest.conditions.Cell`)
in a seeded random order.  Each segment gives two trials: its two clips in both orders (A|B
and B|A).  A participant sees every trial once, in two blocks: one order of every segment,
then the other; which order comes first is balanced within each cell (half of a cell's
segments A|B first) and mirrored between participants ``2k`` and ``2k + 1``, so over a pair of
participants every order is first as often as second.  Everything is a pure function of the
seed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from livedance.errors import LivedanceError


@dataclass(frozen=True)
class SongSpan:
    """A song the segments may come from: ``downbeats`` (s, increasing) and the span
    ``[lo, hi]`` (s) that every condition dances."""

    song: str
    downbeats: tuple[float, ...]
    lo: float
    hi: float


@dataclass(frozen=True)
class Segment:
    """Segment ``index`` of ``song`` from downbeat ``start`` to downbeat ``end`` (s), shown
    in cell ``cell`` (index into the table's cells)."""

    index: int
    song: str
    start: float
    end: float
    cell: int

    @property
    def duration(self) -> float:
        return self.end - self.start


@dataclass(frozen=True)
class Trial:
    """One A/B screen: segment ``segment`` with its cell's side ``left`` (``"a"`` or ``"b"``)
    on the left and the other on the right."""

    id: str
    segment: int
    left: str

    @property
    def right(self) -> str:
        return "b" if self.left == "a" else "a"


@dataclass(frozen=True)
class Layout:
    """Segments, trials and the sibling pairs ``(first, second)`` of trial ids (the same
    segment in both orders; ``first`` is what even-numbered participants see in block 1)."""

    seed: int
    seconds: float
    segments: list[Segment]
    trials: list[Trial]
    pairs: list[tuple[str, str]]

    def trial(self, tid: str) -> Trial:
        return self._by_id()[tid]

    def _by_id(self) -> dict[str, Trial]:
        return {t.id: t for t in self.trials}

    def to_dict(self) -> dict:
        return {"seed": self.seed, "seconds": self.seconds,
                "segments": [asdict(s) for s in self.segments],
                "trials": [asdict(t) for t in self.trials],
                "pairs": [list(p) for p in self.pairs]}

    @classmethod
    def from_dict(cls, d: dict) -> Layout:
        return cls(int(d["seed"]), float(d["seconds"]), [Segment(**s) for s in d["segments"]],
                   [Trial(**t) for t in d["trials"]], [tuple(p) for p in d["pairs"]])


def bar_windows(downbeats, lo: float, hi: float, seconds: float) -> list[tuple[float, float]]:
    """Candidate windows ``(start, end)``: from a downbeat at or after ``lo`` to the downbeat
    nearest ``start + seconds`` (at least half of ``seconds`` later), when that is by ``hi``."""
    d = np.sort(np.asarray(downbeats, dtype=float))
    out = []
    for i, s in enumerate(d):
        if s < lo - 1e-9:
            continue
        later = d[i + 1:]
        later = later[later - s >= 0.5 * seconds]
        if not len(later):
            break
        e = float(later[np.argmin(np.abs(later - s - seconds))])
        if e > hi + 1e-9:  # the bar line nearest the length is past the span
            break
        out.append((float(s), e))
    return out


def pick_segments(songs: list[SongSpan], n: int, seconds: float,
                  rng: np.random.Generator) -> list[tuple[str, float, float]]:
    """``n`` non-overlapping windows ``(song, start, end)`` spread over ``songs``: the songs
    take turns in a seeded order, each taking a random window that overlaps none it has."""
    cands = {s.song: bar_windows(s.downbeats, s.lo, s.hi, seconds) for s in songs}
    order = [s.song for s in songs if cands[s.song]]
    rng.shuffle(order)
    chosen: dict[str, list[tuple[float, float]]] = {k: [] for k in order}
    picked: list[tuple[str, float, float]] = []
    while len(picked) < n and order:
        for song in list(order):
            if len(picked) >= n:
                break
            free = [w for w in cands[song]
                    if all(w[1] <= a or w[0] >= b for a, b in chosen[song])]
            if not free:
                order.remove(song)
                continue
            w = free[int(rng.integers(len(free)))]
            chosen[song].append(w)
            picked.append((song, *w))
    if len(picked) < n:
        raise LivedanceError(f"only {len(picked)} non-overlapping segments of ~{seconds:g} s fit "
                             f"in the {len(songs)} song(s); the table needs {n} (give more or "
                             f"longer songs, or fewer segments or --seconds)")
    return picked


def make_layout(songs: list[SongSpan], cell_sizes: list[int], seconds: float,
                seed: int) -> Layout:
    """The whole layout for cells of ``cell_sizes[i]`` segments each (see the module doc)."""
    if seconds <= 0:
        raise LivedanceError(f"--seconds {seconds:g}: must be positive")
    rng = np.random.default_rng(seed)
    n = int(sum(cell_sizes))
    windows = pick_segments(songs, n, seconds, rng)
    slots = np.repeat(np.arange(len(cell_sizes)), cell_sizes)
    rng.shuffle(slots)
    segments = [Segment(i, song, a, b, int(c))
                for i, ((song, a, b), c) in enumerate(zip(windows, slots))]
    ids = tokens(rng, 2 * n, 6, prefix="t")
    trials, pairs = [], []
    for seg in segments:
        ab, ba = Trial(ids.pop(), seg.index, "a"), Trial(ids.pop(), seg.index, "b")
        trials += [ab, ba]
        pairs.append((ab, ba))
    # which order even participants see first: half of each cell's segments A|B first
    ordered = []
    for c in range(len(cell_sizes)):
        mine = [p for p, s in zip(pairs, segments) if s.cell == c]
        k = len(mine)
        first_ab = np.zeros(k, bool)
        first_ab[: k // 2 + (int(rng.integers(2)) if k % 2 else 0)] = True
        rng.shuffle(first_ab)
        ordered += [(p[0].id, p[1].id) if f else (p[1].id, p[0].id) for p, f in zip(mine, first_ab)]
    ordered.sort()  # by trial id: the order carries no meaning
    trials.sort(key=lambda t: t.id)
    return Layout(int(seed), float(seconds), segments, trials, ordered)


def participant_sequence(pairs: list[tuple[str, str]] | list[list[str]], seed: int,
                         index: int) -> list[str]:
    """The trial ids in the order participant number ``index`` (0, 1, …) sees them.

    Block 1 holds the ``first`` trial of every sibling pair (the ``second`` for odd
    ``index``), block 2 the others, each shuffled with a seed of ``(seed, index)``; the last
    trial of block 1 and the first of block 2 are never the same segment.
    """
    if index < 0:
        raise ValueError("participant index must be >= 0")
    rng = np.random.default_rng([int(seed), int(index)])
    flip = index % 2 == 1
    one = [p[1] if flip else p[0] for p in pairs]
    two = [p[0] if flip else p[1] for p in pairs]
    sib = {a: b for a, b in pairs} | {b: a for a, b in pairs}
    one = [one[i] for i in rng.permutation(len(one))]
    two = [two[i] for i in rng.permutation(len(two))]
    if len(two) > 1 and sib[two[0]] == one[-1]:
        two[0], two[1] = two[1], two[0]
    return one + two


def tokens(rng: np.random.Generator, n: int, n_hex: int, prefix: str = "") -> list[str]:
    """``n`` distinct random hex tokens of ``n_hex`` digits (order carries no meaning)."""
    out: list[str] = []
    while len(out) < n:
        t = prefix + "".join(f"{int(v):x}" for v in rng.integers(16, size=n_hex))
        if t not in out:
            out.append(t)
    return out
