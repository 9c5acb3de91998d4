"""Motion for the figures a corpus has no capture of, derived from the capture it has.

The ChoreoNet release has the waltz's music and the expert's waltz figure sequences (3 beats a
bar, every figure 3 or 6 beats) but none of its waltz capture, only the two start-pose takes.
The dance-figure models H^d (thesis §6.2.1) need motion for every figure, so each figure
without a take is given the motion of a captured one, **re-timed so that one step falls on
each of its beats**:

1. The steps of every captured take are found on its beat grid: the weight transfers of
   :mod:`livedance.motion.steps` (a rumba box gives quick, quick, slow twice).
2. A *window* of a take is ``n`` consecutive steps plus the end (the next step, or one median
   step interval after the last), ``n`` = the target figure's beats.  The window is warped
   onto the target's beats with a monotone cubic (PCHIP) time map through ``step k → beat k``
   and ``end → beat n``: the figure starts on its first step, steps on every beat and hands
   over to the next figure on the next step.  A 4/4 rumba box's quick-quick-slow becomes a
   3/4 box's one-two-three; tango's slows and quicks become even beats.
3. Windows are scored by how much they must be re-timed: with ``r_k`` the ratio of the
   ``k``-th step's duration in the capture (s) to the target style's beat (s),
   ``score = std(log r) + 0.5·|mean(log r)|`` (0 = the capture already steps once per target
   beat at the target tempo); a window needing any step faster or slower than ``max_ratio``
   is not used.  Donors of another style than the target cost ``other_style`` more, so a
   partly captured style borrows from its own figures first.  Start/end poses (figure 0) are
   neither donors nor derived.
4. The starting foot of each derived figure comes from the choreographies: with one step per
   beat a 3-beat figure hands the next figure the other foot and a 6-beat one the same foot,
   so the consecutive pairs of derived figures in the expert's sequences constrain their
   starting feet; :func:`infer_first_feet` picks the assignment that satisfies most pairs
   (on the 12 ChoreoNet waltz pieces 207 of 231 pairs, 89.6 %; 64.7 % when the sequences are
   shuffled; the rest are presumably figures whose step count is not one per beat).
5. Figures are assigned greedily, the most frequent first: the best window with the wanted
   first foot, each further use of a donor figure costing ``reuse`` and no window serving two
   figures (so that different figures look different).  The windows of the donor's other
   takes that start within 0.75 beat of the chosen one (same foot) are taken too, so H^d sees
   every take.

What the motion then is, honestly: the captured dancers' steps (and arm, torso and turn) of
another dance, on the waltz's beats and bars.  It is not the expert's waltz figure, whose
capture is not in the release; every derived figure says which capture it was made from
(:attr:`DerivedFigure.source`, stored in the model file and shown by ``choreograph``).  A
corpus that has capture of a figure (e.g. a manifest with waltz takes) trains on that capture
and derives nothing for it.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PchipInterpolator

from livedance.data.corpus import HOLD
from livedance.motion.steps import grid_steps
from livedance.motion.synthesize import (
    FRAMES_PER_BEAT,
    dance_features,
    figure_frames,
    relative_root,
)

#: Defaults of the derivation (see the module docstring).
DERIVE_CONFIG = {"max_ratio": 3.0, "speed_weight": 0.5, "other_style": 0.5, "reuse": 0.3,
                 "sibling_beats": 0.75}


def is_pose(label: str) -> bool:
    """A start/end pose (``"<style>-0"``), which is neither derived nor a donor."""
    return label.endswith("-0")


def label_style(label: str) -> str:
    """The style code of a figure label (``"R-4"`` → ``"R"``)."""
    return label.split("-")[0]


@dataclass
class CapturedTake:
    """One capture take on the beat grid: ``frames (n_beats·FPB, D)`` model frames, its
    ``steps`` (beats) and the ``feet`` taking the weight, ``beat_s`` its beat period (s)."""

    label: str
    take: str
    n_beats: int
    frames: np.ndarray
    beat_s: float
    steps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    feet: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype="<U1"))


@dataclass
class StepWindow:
    """``n`` steps of a take and its end: ``times (n + 1,)`` in the take's beats, ``first``
    the index of the first step in the take's steps, ``foot`` its foot, ``ratios (n,)`` each
    step's duration over the target beat (both in s), ``score`` (0 = no re-timing)."""

    label: str
    take: str
    first: int
    times: np.ndarray
    foot: str
    ratios: np.ndarray
    score: float


@dataclass
class Target:
    """A figure to derive: ``n_beats`` (its most common length), the ``beat_s`` period (s)
    and ``meter`` of its style, ``count`` instances in the choreographies."""

    label: str
    n_beats: int
    beat_s: float
    meter: int
    count: int = 0

    @property
    def style(self) -> str:
        return label_style(self.label)


@dataclass
class DerivedFigure:
    """A derived figure: its ``windows`` (one per donor take used), the warped grid
    ``frames`` (one ``(n_beats·FPB, D)`` array per window) and ``source``, the JSON-ready
    record of where the motion came from (see :func:`source_text`)."""

    label: str
    n_beats: int
    windows: list[StepWindow]
    frames: list[np.ndarray]
    source: dict


# --------------------------------------------------------------------------------------------
# windows of steps and their warp onto beats
# --------------------------------------------------------------------------------------------
def step_windows(tk: CapturedTake, n: int, target_beat_s: float, max_ratio: float = 3.0,
                 speed_weight: float = 0.5) -> list[StepWindow]:
    """Every window of ``n`` consecutive steps (+ end) of take ``tk`` that can be re-timed to
    one step per target beat of ``target_beat_s`` s (see the module docstring, 2–3)."""
    s = np.asarray(tk.steps, dtype=float)
    out = []
    if len(s) < n or n < 1:
        return out
    for first in range(len(s) - n + 1):
        t = s[first:first + n]
        if first + n < len(s):
            end = s[first + n]
        else:
            gaps = np.diff(s[max(0, first - 1):first + n])
            end = t[-1] + (float(np.median(gaps)) if len(gaps) else 1.0)
            if end > tk.n_beats:
                continue
        times = np.append(t, end)
        ratios = np.diff(times) * tk.beat_s / target_beat_s
        if np.any(ratios <= 0) or np.any(ratios > max_ratio) or np.any(ratios < 1 / max_ratio):
            continue
        lr = np.log(ratios)
        score = float(np.std(lr) + speed_weight * abs(np.mean(lr)))
        out.append(StepWindow(tk.label, tk.take, first, times, str(tk.feet[first]), ratios,
                              score))
    return out


def warp_window(frames: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Grid frames ``(L_d, D)`` of a take → ``(n·FPB, D)`` with the window's step ``k`` (at
    take beat ``times[k]``) on beat ``k`` and its end on beat ``n = len(times) − 1``.

    The time map is the monotone cubic through ``(k, times[k])`` (continuous speed at the
    steps); rows are interpolated linearly; the root is made relative to the window's start.
    """
    x = np.asarray(frames, dtype=float)
    times = np.asarray(times, dtype=float)
    n = len(times) - 1
    u = np.arange(n * FRAMES_PER_BEAT) / FRAMES_PER_BEAT  # target beats of the output frames
    src = PchipInterpolator(np.arange(n + 1, dtype=float), times)(u) * FRAMES_PER_BEAT
    src = np.clip(src, 0.0, len(x) - 1.0)
    i = np.minimum(np.floor(src).astype(int), len(x) - 2)
    f = (src - i)[:, None]
    return relative_root(x[i] * (1 - f) + x[i + 1] * f)


# --------------------------------------------------------------------------------------------
# starting feet from the choreographies
# --------------------------------------------------------------------------------------------
def foot_pairs(sequences: list[list[tuple[str, int]]], labels: set[str]
               ) -> list[tuple[str, str, int]]:
    """``(a, b, flip)`` for every consecutive pair of ``labels`` in the ``(label, n_beats)``
    sequences: with one step per beat, ``b`` starts on ``a``'s first foot if ``a`` has an even
    number of beats (``flip = 0``) and on the other foot if odd (``flip = 1``)."""
    out = []
    for seq in sequences:
        for (a, na), (b, _) in zip(seq, seq[1:]):
            if a in labels and b in labels:
                out.append((a, b, int(na) % 2))
    return out


def infer_first_feet(pairs: list[tuple[str, str, int]], restarts: int = 20, seed: int = 0
                     ) -> tuple[dict[str, int], int]:
    """Starting foot bit per label (0/1, up to one global flip) satisfying the most ``pairs``
    ``foot(b) = foot(a) xor flip``, and how many it satisfies.

    Local search (single flips while the count rises) from ``restarts`` seeded random starts
    and from the propagation of the first label; exact on ChoreoNet's 22 waltz figures
    (checked against all 2^21 assignments in ``bench/waltz.py``).  Labels in no pair are
    absent from the result.
    """
    labs = sorted({x for a, b, _ in pairs for x in (a, b)})
    if not labs:
        return {}, 0
    idx = {lab: i for i, lab in enumerate(labs)}
    A = np.array([idx[a] for a, _, _ in pairs])
    B = np.array([idx[b] for _, b, _ in pairs])
    F = np.array([f for _, _, f in pairs])

    def agree(x):
        return int(np.sum(x[B] == (x[A] ^ F)))

    def climb(x):
        best = agree(x)
        improved = True
        while improved:
            improved = False
            for i in range(len(x)):
                x[i] ^= 1
                a = agree(x)
                if a > best:
                    best, improved = a, True
                else:
                    x[i] ^= 1
        return x, best

    rng = np.random.default_rng(seed)
    starts = [np.zeros(len(labs), dtype=np.int64)]
    starts += [rng.integers(0, 2, len(labs)) for _ in range(restarts)]
    best_x, best = None, -1
    for x0 in starts:
        x, a = climb(x0.copy())
        if x[0] == 1:  # one representative of the global flip
            x ^= 1
        if a > best or (a == best and tuple(x) < tuple(best_x)):
            best_x, best = x, a
    return {lab: int(best_x[i]) for lab, i in idx.items()}, best


# --------------------------------------------------------------------------------------------
# assignment
# --------------------------------------------------------------------------------------------
def take_steps(tk: CapturedTake, skeleton) -> CapturedTake:
    """``tk`` with its steps found on its grid frames (:func:`~livedance.motion.steps.
    grid_steps`)."""
    tk.steps, tk.feet = grid_steps(tk.frames, skeleton)
    return tk


def _candidates(target: Target, donors: dict[str, list[CapturedTake]], cfg: dict
                ) -> list[tuple[float, str, list[StepWindow]]]:
    """``(score, donor label, windows)`` candidates for ``target``: each window of each take
    with the windows of the donor's other takes that start near it on the same foot."""
    out = []
    for lab in sorted(donors):
        per_take = [step_windows(tk, target.n_beats, target.beat_s, cfg["max_ratio"],
                                 cfg["speed_weight"]) for tk in donors[lab]]
        extra = cfg["other_style"] if label_style(lab) != target.style else 0.0
        for k, wins in enumerate(per_take):
            for w in wins:
                group = [w]
                for j, other in enumerate(per_take):
                    if j == k:
                        continue
                    near = [v for v in other if v.foot == w.foot
                            and abs(v.times[0] - w.times[0]) <= cfg["sibling_beats"]]
                    if near:
                        group.append(min(near, key=lambda v: (v.score, v.first)))
                group.sort(key=lambda v: v.take)
                out.append((float(np.mean([v.score for v in group])) + extra, lab, group))
    return out


def assign_donors(targets: list[Target], donors: dict[str, list[CapturedTake]],
                  first_feet: dict[str, str], config: dict | None = None
                  ) -> dict[str, list[StepWindow]]:
    """Windows for each target (module docstring, 5): ``label → windows`` (targets without a
    usable window are absent).  ``first_feet``: wanted first foot per label (``"L"``/``"R"``),
    a label without one takes the best window of either foot."""
    cfg = dict(DERIVE_CONFIG)
    cfg.update(config or {})
    uses: Counter = Counter()
    used: set[tuple[str, int]] = set()  # no window serves two figures
    out: dict[str, list[StepWindow]] = {}
    cache: dict[tuple, list] = {}
    for tg in sorted(targets, key=lambda t: (-t.count, t.label)):
        key = (tg.n_beats, round(tg.beat_s, 6), tg.style)
        if key not in cache:
            cache[key] = _candidates(tg, donors, cfg)
        cands = cache[key]
        want = first_feet.get(tg.label)
        free = [c for c in cands if not any((w.take, w.first) in used for w in c[2])]
        pool = [c for c in free if want is None or c[2][0].foot == want] or free
        if not pool:
            continue
        best = min(pool, key=lambda c: (c[0] + cfg["reuse"] * uses[c[1]], c[1],
                                        c[2][0].take, c[2][0].first))
        uses[best[1]] += 1
        used.update((w.take, w.first) for w in best[2])
        out[tg.label] = best[2]
    return out


def source_text(src: dict) -> str:
    """One line saying where a figure's motion came from, e.g. ``"captured: C-3-1, C-3-2"``
    or ``"derived from R-1 takes R-1-1, R-1-2: 3 steps put on the beats of one 3-beat bar
    (from 4 beats per bar), left foot first"``."""
    kind = src.get("kind")
    if kind == "captured":
        return "captured: " + ", ".join(src.get("takes", []))
    if kind == "derived":
        n, meter = int(src["n_beats"]), src.get("beats_per_bar") or [None, None]
        bars = n / meter[1] if meter[1] else None
        where = (f"{'one' if bars == 1 else f'{bars:g}'} {meter[1]}-beat bar"
                 f"{'' if bars == 1 else 's'}" if bars else f"{n} beats")
        frm = f" (from {meter[0]} beats per bar)" if meter[0] and meter[0] != meter[1] else ""
        foot = {"L": "left", "R": "right"}.get(src.get("first_foot"), "")
        return (f"derived from {src['from']} take{'s' if len(src['takes']) > 1 else ''} "
                f"{', '.join(src['takes'])}: {n} steps put on the beats of {where}{frm}"
                + (f", {foot} foot first" if foot else ""))
    return str(src.get("text") or "unknown")


# --------------------------------------------------------------------------------------------
# the whole H^d training set
# --------------------------------------------------------------------------------------------
def derive_targets(performances, captured: set[str]) -> tuple[list[Target], dict, dict]:
    """Figures of ``performances`` to derive (neither captured, nor a pose, nor HOLD), and
    per style its meter and its ``(label, n_beats)`` sequences: ``(targets, meters,
    sequences)``."""
    lengths: dict[str, Counter] = {}
    periods: dict[str, list[float]] = {}
    meters_seen: dict[str, Counter] = {}
    sequences: dict[str, list] = {}
    for p in performances:
        if not p.figures:
            continue
        b = np.asarray(p.beats, dtype=float)
        if len(b) > 1:
            periods.setdefault(p.style, []).extend(np.diff(b).tolist())
        if len(p.beat_in_bar):
            meters_seen.setdefault(p.style, Counter())[int(np.max(p.beat_in_bar))] += 1
        sequences.setdefault(p.style, []).append([(f.label, f.n_beats) for f in p.figures])
        for f in p.figures:
            lengths.setdefault(f.label, Counter())[int(f.n_beats)] += 1
    meters = {st: c.most_common(1)[0][0] for st, c in meters_seen.items()}
    targets = []
    for lab in sorted(lengths):
        if lab == HOLD or is_pose(lab) or lab in captured:
            continue
        st = label_style(lab)
        if st not in periods:
            continue
        c = lengths[lab]
        n = max(c.items(), key=lambda kv: (kv[1], -kv[0]))[0]
        targets.append(Target(lab, int(n), float(np.median(periods[st])),
                              int(meters.get(st, 4)), int(sum(c.values()))))
    return targets, meters, sequences


def derive_figures(captured: dict[str, list[CapturedTake]], performances, skeleton,
                   config: dict | None = None) -> tuple[dict[str, DerivedFigure], dict]:
    """Derived figures for every figure of ``performances`` without capture
    (``captured``: ``label → takes`` on the grid), and a report ``{"feet": {style: {"pairs",
    "agree"}}, "not_derived": [...], "config": {...}}``."""
    cfg = dict(DERIVE_CONFIG)
    cfg.update(config or {})
    targets, meters, sequences = derive_targets(performances, set(captured))
    donors = {lab: [take_steps(tk, skeleton) for tk in tks]
              for lab, tks in captured.items() if not is_pose(lab)}
    report: dict = {"feet": {}, "not_derived": [], "config": cfg}
    if not targets or not donors:
        report["not_derived"] = [t.label for t in targets]
        return {}, report
    bits: dict[str, int] = {}
    for st in sorted({t.style for t in targets}):
        labs = {t.label for t in targets if t.style == st}
        pairs = foot_pairs(sequences.get(st, []), labs)
        b, agree = infer_first_feet(pairs)
        bits.update(b)
        report["feet"][st] = {"pairs": len(pairs), "agree": agree}
    # the bits are relative: take the global orientation whose windows fit best
    best = None
    for flip in (0, 1):
        feet = {lab: "LR"[v ^ flip] for lab, v in bits.items()}
        got = assign_donors(targets, donors, feet, cfg)
        total = sum(np.mean([w.score for w in ws]) for ws in got.values())
        if best is None or (len(got), -total) > (len(best[0]), -best[1]):
            best = (got, total, feet)
    chosen, _, feet = best
    by_take = {(tk.label, tk.take): tk for tks in donors.values() for tk in tks}
    out = {}
    for tg in targets:
        if tg.label not in chosen:
            report["not_derived"].append(tg.label)
            continue
        wins = chosen[tg.label]
        frames = [warp_window(by_take[(w.label, w.take)].frames, w.times) for w in wins]
        donor = wins[0].label
        src = {"kind": "derived", "from": donor, "takes": [w.take for w in wins],
               "n_beats": tg.n_beats,
               "beats_per_bar": [meters.get(label_style(donor)), tg.meter],
               "first_foot": wins[0].foot, "wanted_foot": feet.get(tg.label),
               "donor_beats": [[round(float(w.times[0]), 3), round(float(w.times[-1]), 3)]
                               for w in wins],
               "speed": round(float(np.mean([np.mean(w.ratios) for w in wins])), 3),
               "score": round(float(np.mean([w.score for w in wins])), 4)}
        src["text"] = source_text(src)
        out[tg.label] = DerivedFigure(tg.label, tg.n_beats, wins, frames, src)
    return out, report


def motion_training_data(takes: dict, skeleton, subjects: dict | None = None,
                         performances=(), config: dict | None = None):
    """H^d training arrays with their provenance: the captured takes (as
    :func:`livedance.learn.model.dance_training_data` makes them) plus the figures of
    ``performances`` without capture, derived from them (:func:`derive_figures`).

    Returns ``(features, trajectories, frames_per_beat, sources, report)``: ``label → list of
    [Δf, Δ²f] arrays``, ``label → list of grid frames``, :data:`FRAMES_PER_BEAT`,
    ``label → source record`` (``{"kind": "captured", "takes": [...]}`` or a derived one, see
    :func:`derive_figures`; each with its ``"text"``) and the derivation report (``feet``: per
    style the consecutive pairs of derived figures and how many the starting feet satisfy;
    ``not_derived``; ``config``).
    """
    subjects = subjects or {}
    feats: dict[str, list[np.ndarray]] = {}
    trajs: dict[str, list[np.ndarray]] = {}
    sources: dict[str, dict] = {}
    captured: dict[str, list[CapturedTake]] = {}
    for label, tks in takes.items():
        for tk in tks:
            a = np.asarray(tk.angles, dtype=np.float64)
            if len(a) < 8 or not tk.n_beats:
                continue
            x = figure_frames(a, tk.n_beats, skeleton, subjects.get(tk.subject))
            feats.setdefault(label, []).append(dance_features(x))
            trajs.setdefault(label, []).append(x)
            captured.setdefault(label, []).append(CapturedTake(
                label, tk.take, int(tk.n_beats), x, len(a) / float(tk.fps) / tk.n_beats))
    for label, cts in captured.items():
        sources[label] = {"kind": "captured", "takes": [c.take for c in cts]}
        sources[label]["text"] = source_text(sources[label])
    derived, report = derive_figures(captured, list(performances), skeleton, config)
    for label, d in derived.items():
        feats[label] = [dance_features(x) for x in d.frames]
        trajs[label] = list(d.frames)
        sources[label] = d.source
    return feats, trajs, float(FRAMES_PER_BEAT), sources, report
