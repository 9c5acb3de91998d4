"""How the live engine's style decisions behave, cross-validated on the ChoreoNet music.

    python bench/live_styles.py [--data ../shared/data] [--folds 5] [--cut 60]

The engine classifies a section's first ``style_seconds`` (8 s), then re-checks the last 8 s
every 16 s and changes the dance after ``switch_windows`` confident votes in a row for another
style (``livedance.live.engine``).  Here the same policy runs on the style windows of held-out
pieces (5 folds by piece; each fold's classifier never heard them), with the beats of the
*online* tracker run on each piece (as the engine hears them):

* within one piece every change is a mistake unless the first decision was wrong and the
  change is to the true style (a correction);
* for every ordered pair of held-out pieces of different styles in a fold, piece A's first
  ``--cut`` s followed by piece B (a DJ's cut, mid-window; B's beats as the tracker gave them on
  B alone): does the dance follow to B's style, and how long after the cut.

Rows, measured in the same run: the style decided once (the baseline: never a wrong change,
never follows a new piece); the rule with the classifier's own rhythm weight (1) on every beat
of the window (the engine of the previous round); the engine's window settings (rhythm weight
2, the tracker's first 5 s of beats left out) with several vote rules.
"""

from __future__ import annotations

import argparse
import inspect
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _data import choreonet_songs  # noqa: E402

from livedance.learn.evaluation import fold_assignment  # noqa: E402
from livedance.learn.model import DEFAULT_CONFIG, _fit_style  # noqa: E402
from livedance.live.engine import LiveEngine  # noqa: E402

FPS = 100
_D = {k: v.default for k, v in inspect.signature(LiveEngine).parameters.items()}
ENGINE = (float(_D["rhythm_weight"]), float(_D["settle_seconds"]))


def online_beats(data: Path, song) -> tuple[np.ndarray, np.ndarray]:
    from livedance.audio.beats import OnlineBeatTracker
    from livedance.audio.io import load_audio

    st, num = song.perf.id.split("-")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        y, _ = load_audio(data / "choreonet" / "music" / st / f"{num}.mp3", sr=22050,
                          allow_truncated=True)
    r = OnlineBeatTracker(22050).track(y)
    return np.asarray(r.beats), np.asarray(r.beat_in_bar)


def windows(clf, mfcc, beats, bib, ends, rhythm_weight, settle, seconds=8.0):
    """``[(end_s, style, confidence)]`` of the windows ``[end - seconds, end]``; the rhythm
    term from the window's beats after ``settle`` s of the stream."""
    out = []
    for w in ends:
        a, e = int(round((w - seconds) * FPS)), int(round(w * FPS))
        m = (beats >= max(w - seconds, settle)) & (beats <= w)
        b, bb = (beats[m], bib[m]) if m.sum() >= 4 else (None, None)
        st, conf, _ = clf.predict(mfcc[a:e], b, bb, rhythm_weight)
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
    beats = {s.perf.id: online_beats(Path(a.data), s) for s in songs}
    cfg = dict(DEFAULT_CONFIG)
    # (votes in a row, minimum confidence, rhythm weight, settle s)
    previous = (2, 0.6, 1.0, 0.0)
    conf = float(_D["switch_confidence"])
    policies = [previous, (2, conf, *ENGINE), (2, 0.6, *ENGINE), (1, conf, *ENGINE),
                (3, conf, *ENGINE), (2, 0.9, *ENGINE)]
    single = {p: {"wrong": 0, "fixed": 0, "minutes": 0.0, "right_40": 0, "right_time": 0.0,
                  "first": 0} for p in policies}
    mixes = {p: [] for p in policies}
    pieces = 0
    for k in range(a.folds):
        train = [s for s, f in zip(songs, fold_of, strict=True) if f != k]
        test = [s for s, f in zip(songs, fold_of, strict=True) if f == k]
        if not test:
            continue
        clf = _fit_style(train, cfg)
        for s in test:
            p, (bt, bib) = s.perf, beats[s.perf.id]
            dur = len(s.mfcc) / FPS
            ends = np.arange(8.0, dur + 1e-9, 16.0)
            if len(ends) < 2:
                continue
            pieces += 1
            for pol in policies:
                dec = policy(windows(clf, s.mfcc, bt, bib, ends, pol[2], pol[3]), *pol[:2])
                r = single[pol]
                r["first"] += dec[0][1] == p.style
                for i, (_, st) in enumerate(dec[1:], 1):
                    if st == p.style and dec[i - 1][1] != p.style:
                        r["fixed"] += 1
                    else:
                        r["wrong"] += 1
                r["minutes"] += dur / 60.0
                r["right_40"] += [st for t, st in dec if t <= 41.0][-1] == p.style
                times = [t for t, _ in dec] + [dur]  # share of the piece in the right style
                r["right_time"] += sum((times[i + 1] - times[i]) for i, (_, st)
                                       in enumerate(dec) if st == p.style) / (dur - dec[0][0])
        for sa in test:
            for sb in test:
                if sa.perf.style == sb.perf.style or len(sa.mfcc) < a.cut * FPS:
                    continue
                mf = np.concatenate([sa.mfcc[: int(a.cut * FPS)], sb.mfcc])
                (ba, ia), (bb_, ib) = beats[sa.perf.id], beats[sb.perf.id]
                bt = np.concatenate([ba[ba < a.cut], bb_ + a.cut])
                bib = np.concatenate([ia[ba < a.cut], ib])
                ends = np.arange(8.0, min(len(mf) / FPS, a.cut + 64.0) + 1e-9, 16.0)
                for pol in policies:
                    dec = policy(windows(clf, mf, bt, bib, ends, pol[2], pol[3]), *pol[:2])
                    followed = next((t - a.cut for t, st in dec
                                     if t >= a.cut and st == sb.perf.style), None)
                    mixes[pol].append(followed)
    print(f"{pieces} held-out pieces, {a.folds} folds by piece, online-tracker beats; mixes: "
          f"piece A's first {a.cut:g} s, then piece B of another style "
          f"({len(mixes[policies[0]])} ordered pairs within folds)\n")
    print(f"{'policy':46s} {'first ok':>9s} {'wrong/h':>8s} {'fixes':>6s} {'ok at 40 s':>11s} "
          f"{'ok time':>8s} {'follows B':>10s} {'lag s':>6s}")
    base = single[previous]
    b0 = 100 * base["first"] / pieces
    print(f"{'decided once (baseline)':46s} {b0:8.1f}% {0.0:8.1f} {0:6d} {b0:10.1f}% "
          f"{b0:7.1f}% {0.0:9.1f}% {'-':>6s}")
    for pol in policies:
        r = single[pol]
        lags = [f for f in mixes[pol] if f is not None]
        name = f"{pol[0]} vote(s) >= {pol[1]:.1f}, rhythm x{pol[2]:g}, settle {pol[3]:g} s"
        name += " (prev.)" if pol == previous else (" *" if pol == policies[1] else "")
        print(f"{name:46s} {100 * r['first'] / pieces:8.1f}% "
              f"{r['wrong'] / max(r['minutes'], 1e-9) * 60:8.1f} {r['fixed']:6d} "
              f"{100 * r['right_40'] / pieces:10.1f}% {100 * r['right_time'] / pieces:7.1f}% "
              f"{100 * len(lags) / max(len(mixes[pol]), 1):9.1f}% "
              f"{np.median(lags) if lags else float('nan'):6.1f}")
    print("\n* the engine's defaults (recheck_seconds 16 on the last 8 s, switch_windows 2, "
          f"switch_confidence {conf:g}, rhythm_weight {ENGINE[0]:g}, settle_seconds "
          f"{ENGINE[1]:g})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
