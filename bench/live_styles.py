"""How the live engine's style re-check behaves, cross-validated on the ChoreoNet music.

    python bench/live_styles.py [--data ../shared/data] [--folds 5]

The engine classifies a section's first ``style_seconds`` (8 s), then re-checks the last 8 s
every 16 s and changes the dance after ``switch_windows`` confident votes in a row for another
style (``livedance.live.engine``).  Here the same policy runs on the style windows of held-out
pieces (5 folds by piece; each fold's classifier never heard them):

* within one piece every change is a mistake unless the first decision was wrong and the
  change is to the true style (a correction);
* for every ordered pair of held-out pieces of different styles in a fold, piece A's first
  60 s followed by piece B (a DJ's cut, mid-window): does the dance follow to B's style, and
  how long after the cut.

The baseline measured in the same run is the engine before re-checks (the style decided once):
never a wrong change, never follows a new piece.  The windows' beats (for the rhythm term) are
the corpus's machine beats; the engine uses its online tracker's (beat F 88 against them).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _data import choreonet_songs  # noqa: E402

from livedance.learn.evaluation import fold_assignment  # noqa: E402
from livedance.learn.model import DEFAULT_CONFIG, _fit_style  # noqa: E402

FPS = 100


def windows(clf, mfcc, beats, bib, ends, seconds=8.0, first=8.0):
    """``[(end_s, style, confidence)]`` of the windows ``[end - seconds, end]`` (the first
    one ``first`` s long)."""
    out = []
    for i, w in enumerate(ends):
        seconds_i = first if i == 0 else seconds
        a, e = int(round((w - seconds_i) * FPS)), int(round(w * FPS))
        m = (beats >= w - seconds_i) & (beats <= w)
        b, bb = (beats[m], bib[m]) if m.sum() >= 4 else (None, None)
        st, conf, _ = clf.predict(mfcc[a:e], b, bb)
        out.append((w, st, conf))
    return out


def policy(wins, votes_needed, min_conf):
    """The engine's rule: the first window sets the style; ``votes_needed`` confident votes in
    a row for another style change it.  Returns ``[(time, style)]`` of every decision."""
    cur, cand, votes = wins[0][1], "", 0
    out = [(wins[0][0], cur)]
    for w, st, conf in wins[1:]:
        if st != cur and conf >= min_conf:
            votes = votes + 1 if st == cand else 1
            cand = st
        else:
            votes, cand = 0, ""
        if votes >= votes_needed:
            cur, cand, votes = st, "", 0
            out.append((w, cur))
    return out


def policy_cumulative(clf, mfcc, beats, bib, ends, votes_needed, min_conf, cum_conf,
                      max_cum=60.0, seconds=8.0):
    """The rule above, plus: the window from the dance's start (at most ``max_cum`` s) voting
    for another style with confidence >= ``cum_conf`` changes it at once (a wrong first guess
    corrected by more of the same piece)."""
    first = windows(clf, mfcc, beats, bib, ends[:1], seconds)[0]
    cur, cand, votes, since = first[1], "", 0, ends[0] - seconds
    out = [(ends[0], cur)]
    for w in ends[1:]:
        _, st, conf = windows(clf, mfcc, beats, bib, [w], seconds)[0]
        L = min(w - since, max_cum)
        _, cst, cconf = windows(clf, mfcc, beats, bib, [w], L, L)[0]
        if st != cur and conf >= min_conf:
            votes = votes + 1 if st == cand else 1
            cand = st
        else:
            votes, cand = 0, ""
        new = st if votes >= votes_needed else (cst if cst != cur and cconf >= cum_conf
                                                 else None)
        if new is not None:
            cur, cand, votes, since = new, "", 0, w - seconds
            out.append((w, cur))
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--cut", type=float, default=60.0, help="seconds of piece A in a mix (60)")
    a = ap.parse_args()
    songs = choreonet_songs(a.data, music_only=True)
    if songs is None:
        return 0
    danced = [s for s in songs if s.perf.figures]
    extra = [s for s in songs if not s.perf.figures]
    songs = danced + extra
    fold_of = np.concatenate([fold_assignment(danced, a.folds, 0),
                              fold_assignment(extra, a.folds, 1)]).astype(int)
    cfg = dict(DEFAULT_CONFIG)
    # (votes in a row, minimum confidence, re-check window s)
    policies = [(2, 0.6, 8.0), (1, 0.6, 8.0), (3, 0.6, 8.0), (2, 0.8, 8.0), (2, 0.6, 16.0),
                (2, 0.6, 8.0, 0.6), (2, 0.6, 8.0, 0.8)]  # 4th: + the window since the start
    lengths = sorted({p[2] for p in policies})
    single = {p: {"wrong": 0, "fixed": 0, "minutes": 0.0, "right_40": 0, "right_time": 0.0}
              for p in policies}
    first_ok = 0
    mixes = {p: [] for p in policies}
    first_lengths = (8.0, 12.0, 16.0, 24.0, 32.0)
    first_by_len = dict.fromkeys(first_lengths, 0)
    pieces = 0
    for k in range(a.folds):
        train = [s for s, f in zip(songs, fold_of, strict=True) if f != k]
        test = [s for s, f in zip(songs, fold_of, strict=True) if f == k]
        if not test:
            continue
        clf = _fit_style(train, cfg)
        for s in test:
            p = s.perf
            dur = len(s.mfcc) / FPS
            ends = np.arange(8.0, dur + 1e-9, 16.0)
            if len(ends) < 2:
                continue
            pieces += 1
            wl = {L: windows(clf, s.mfcc, p.beats, p.beat_in_bar, ends, L) for L in lengths}
            first_ok += wl[lengths[0]][0][1] == p.style
            for L in first_lengths:
                st, _, _ = clf.predict(s.mfcc[: int(L * FPS)], *(
                    (p.beats[p.beats <= L], p.beat_in_bar[p.beats <= L])))
                first_by_len[L] += st == p.style
            for pol in policies:
                dec = policy(wl[pol[2]], *pol[:2]) if len(pol) == 3 else policy_cumulative(
                    clf, s.mfcc, p.beats, p.beat_in_bar, ends, pol[0], pol[1], pol[3])
                for i, (_, st) in enumerate(dec[1:], 1):
                    if st == p.style and dec[i - 1][1] != p.style:
                        single[pol]["fixed"] += 1
                    else:
                        single[pol]["wrong"] += 1
                single[pol]["minutes"] += dur / 60.0
                at40 = [st for t, st in dec if t <= 41.0][-1]
                single[pol]["right_40"] += at40 == p.style
                # share of the piece (from the first decision on) danced in the right style
                times = [t for t, _ in dec] + [dur]
                single[pol]["right_time"] += sum(
                    (times[i + 1] - times[i]) for i, (_, st) in enumerate(dec) if st == p.style
                ) / max(dur - dec[0][0], 1e-9)
        for sa in test:
            for sb in test:
                if sa.perf.style == sb.perf.style:
                    continue
                na = int(a.cut * FPS)
                if len(sa.mfcc) < na:
                    continue
                mf = np.concatenate([sa.mfcc[:na], sb.mfcc])
                ba, bb_ = sa.perf.beats, sb.perf.beats
                beats = np.concatenate([ba[ba < a.cut], bb_ + a.cut])
                bib = np.concatenate([sa.perf.beat_in_bar[ba < a.cut], sb.perf.beat_in_bar])
                dur = len(mf) / FPS
                ends = np.arange(8.0, min(dur, a.cut + 64.0) + 1e-9, 16.0)
                wl = {L: windows(clf, mf, beats, bib, ends, L) for L in lengths}
                for pol in policies:
                    dec = policy(wl[pol[2]], *pol[:2]) if len(pol) == 3 else policy_cumulative(
                        clf, mf, beats, bib, ends, pol[0], pol[1], pol[3])
                    before = [st for t, st in dec if t < a.cut]
                    after = [(t, st) for t, st in dec if t >= a.cut]
                    followed = next((t - a.cut for t, st in after if st == sb.perf.style), None)
                    mixes[pol].append((before[-1] if before else "", followed))
    print(f"{pieces} held-out pieces, {a.folds} folds by piece; first 8-s window right: "
          f"{first_ok}/{pieces} ({100 * first_ok / max(pieces, 1):.1f} %)")
    print("first window of the piece right, by its length: " + ", ".join(
        f"{L:g} s {100 * n / max(pieces, 1):.1f} %" for L, n in first_by_len.items()))
    print(f"mixes: piece A's first {a.cut:g} s, then piece B of another style "
          f"({len(mixes[policies[0]])} ordered pairs within folds)")
    print()
    base = 100 * first_ok / max(pieces, 1)
    print(f"{'policy':30s} {'wrong changes':>14s} {'per hour':>9s} {'corrections':>12s} "
          f"{'right at 40 s':>14s} {'right time':>11s} {'follows B':>10s} {'median lag s':>13s}")
    print(f"{'decided once (baseline)':30s} {0:14d} {0.0:9.1f} {0:12d} {base:13.1f}% "
          f"{base:10.1f}% {'0.0 %':>10s} {'-':>13s}")
    for pol in policies:
        r = single[pol]
        lags = [f for _, f in mixes[pol] if f is not None]
        share = 100 * len(lags) / max(len(mixes[pol]), 1)
        name = f"{pol[0]} vote(s), conf >= {pol[1]:.1f}, {pol[2]:g} s"
        if len(pol) == 4:
            name = f"default + since start >= {pol[3]:.1f}"
        if pol == policies[0]:
            name += " *"
        print(f"{name:30s} {r['wrong']:14d} {r['wrong'] / max(r['minutes'], 1e-9) * 60:9.1f} "
              f"{r['fixed']:12d} {100 * r['right_40'] / pieces:13.1f}% "
              f"{100 * r['right_time'] / pieces:10.1f}% {share:9.1f} % "
              f"{np.median(lags) if lags else float('nan'):13.1f}")
    print("\n* the engine's default (recheck_seconds 16 on the last 8 s, switch_windows 2, "
          "switch_confidence 0.6)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
