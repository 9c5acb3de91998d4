"""What the music gate costs the accents on corpus songs, and whether a longer look at the
beat could have kept it open (issue 17, parts 3 and 4).

    OPENBLAS_NUM_THREADS=1 python bench/gate_losses.py [--data ../shared/data]
        [--songs R/1 W/14 ...] [--worst 4]

Every corpus song (or ``--songs``) is played as live through ``LiveEngine`` (512-sample
blocks, read-ahead 0, style classified, 60 fps), as ``bench/accents.py`` does.  Per song,
from 10 s on:

* the share of the annotated beats that fall where the music gate was closed (the dancer
  stands there: no beat message);
* the F-measure (±70 ms) of the beat messages, and of the tracker's own beats inside and
  outside the closed spans (the tracker goes on when the gate is closed);
* ``if open``: the messages' F had the closed spans been danced at the tracker's F there (an
  upper bound of what keeping the gate open could give).

The songs' ends: the messages after the last annotated beat (the last chord rings while the
gate closes and holds), the mean F without them, and with two rules that would hold them back.

Then, for the ``--worst`` songs with the most closed beats, against the non-music of
``bench/music_gate.py`` (espeak-ng speech, applause, both as made and in a room, pink
noise): the periodicity of the beat activation over a long window — the Pearson correlation
of ``sqrt(P(beat) + P(downbeat))`` with itself at the best beat lag (55–215 BPM) over the
last 3, 6 and 9 s, every 0.5 s — as percentiles (10, 50, 90, 99).  The gate's own hold uses 3 s
at the held lag; a longer window averages more beats.  Where the closed music and the
non-music overlap, no threshold on it keeps the gate open on that music without opening it
on speech or applause.  And a long window is slow: the last lines play 30 s of every song
(from 30 s in) into 20 s of speech or applause in a room and give how long after the
music stopped the best-lag periodicity over each window falls below ``--hold`` (0.25) for good
— how long a hold on it would keep the dancer dancing to the talk (the gate closes a median
1.6 s after the music, ``bench/music_gate.py``).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import mir_eval  # noqa: E402
from accents import LOCKED_S, played  # noqa: E402
from music_gate import nonmusic  # noqa: E402

from livedance.audio.musicgate import MusicGate  # noqa: E402
from livedance.data.beatfile import read_beats  # noqa: E402
from livedance.learn.modelfile import default_model_path, load_model  # noqa: E402
from livedance.live.engine import SR  # noqa: E402

WINDOWS_S = (3.0, 6.0, 9.0)
FPS = 50


def fmeasure(ref: np.ndarray, est: np.ndarray) -> float:
    return 100.0 * mir_eval.beat.f_measure(ref, est, 0.07) if len(ref) and len(est) \
        else float("nan")


def closed_spans(frames: list, t_end: float) -> list[tuple[float, float]]:
    """The spans (s) the music gate was closed, from the engine's ``"gate"`` events."""
    spans, open_, since = [], False, 0.0
    for f in frames:
        for e in f.events:
            if e.kind != "gate":
                continue
            if open_ and not e.data["music"]:
                since = e.t
            elif not open_ and e.data["music"]:
                spans.append((since, e.t))
            open_ = bool(e.data["music"])
    if not open_:
        spans.append((since, t_end))
    return spans


def inside(t: np.ndarray, spans: list) -> np.ndarray:
    m = np.zeros(len(t), bool)
    for a, b in spans:
        m |= (t >= a) & (t < b)
    return m


def song(model, mp3: Path, ref: np.ndarray) -> dict:
    frames, tracked, y = played(model, mp3)  # as bench/accents.py plays it
    dur = len(y) / SR
    sent = np.array([f.time_s for f in frames if f.beat_start is not None])
    spans = closed_spans(frames, dur)
    r = ref[(ref >= LOCKED_S) & (ref < dur)]
    rc = inside(r, spans)
    tc = inside(tracked, spans) & (tracked >= LOCKED_S - 0.2)
    to = ~inside(tracked, spans) & (tracked >= LOCKED_S - 0.2)
    f_sent = fmeasure(r, sent[sent >= LOCKED_S - 0.2])
    f_closed, f_open = fmeasure(r[rc], tracked[tc]), fmeasure(r[~rc], tracked[to])
    share = float(rc.mean()) if len(r) else 0.0
    # the messages' F had the closed beats been danced at the tracker's F there
    if_open = f_sent + share * (f_closed if np.isfinite(f_closed) else 0.0)
    return {"y": y, "spans": spans, "share": share, "f_sent": f_sent, "f_closed": f_closed,
            "f_open": f_open, "if_open": min(if_open, 100.0), "ref": ref, "sent": sent,
            "tracked": tracked, "dur": dur}


def ends(r: dict) -> dict:
    """The song's end: the beat messages after its last annotated beat, and the F of the
    messages without them, or held back by either of two rules a receiver could see: the
    onset flux of the last 1.5 s below the gate's activity level (``min_flux``), or no tracked
    beat reported (0.25 s after it) for more than two beat intervals."""
    ref, sent, tracked, dur = r["ref"], r["sent"], r["tracked"], r["dur"]
    g = MusicGate(SR)
    flux = g.onset_.process(r["y"])[:, 0]
    tf = (np.arange(len(flux)) * g.onset_.hop + g.onset_.win // 2) / SR  # heard by
    c = np.concatenate([[0.0], np.cumsum(flux)])
    n = int(round(1.5 * FPS))
    hi = np.searchsorted(tf, sent, side="right")
    lo = np.maximum(hi - n, 0)
    active = (c[hi] - c[lo]) / np.maximum(hi - lo, 1) >= g.min_flux
    beat_on = np.ones(len(sent), bool)
    for i, m in enumerate(sent):
        known = tracked[tracked <= m - 0.25]
        if len(known) > 2:
            beat_on[i] = m - known[-1] <= 0.25 + 2.0 * np.median(np.diff(known[-9:]))

    def f(keep):
        return fmeasure(ref[(ref >= LOCKED_S) & (ref < dur)], sent[keep & (sent >= LOCKED_S - 0.2)])

    tail = sent > ref[-1] + 0.07
    return {"tail": int(tail.sum()), "no_tail": f(~tail), "flux": f(active), "beats": f(beat_on)}


def periodicity(y: np.ndarray, spans: list | None = None, ends: bool = False) -> dict:
    """The activation's best-lag correlation over each of :data:`WINDOWS_S`, every 0.5 s
    (inside ``spans`` only, if given, the window ending at least 1 s into the span); with
    ``ends``, ``(window end times s, correlations)`` per window."""
    g = MusicGate(SR)
    P = g.act_.process(g.onset_.process(y))
    e = np.sqrt(np.maximum(P[:, 0] + P[:, 1], 0.0))
    lags = np.arange(g.lag_min_, g.lag_max_ + 1)
    out = {}
    for w in WINDOWS_S:
        W = int(round(w * FPS))
        stops = np.arange(W + lags.max(), len(e), FPS // 2)
        if spans is not None:
            t = stops / FPS
            keep = np.zeros(len(stops), bool)
            for a, b in spans:
                keep |= (t >= a + 1.0) & (t < b)
            stops = stops[keep]
        best = np.full(len(stops), np.nan)
        for i, n in enumerate(stops):
            x = e[n - W:n] - e[n - W:n].mean()
            Y = np.stack([e[n - W - lag:n - lag] for lag in lags])
            Y -= Y.mean(axis=1, keepdims=True)
            den = np.sqrt((x @ x) * np.einsum("ij,ij->i", Y, Y))
            r = np.where(den > 1e-12, (Y @ x) / np.maximum(den, 1e-12), 0.0)
            best[i] = r.max()
        out[w] = (stops / FPS, best) if ends else best
    return out


def pct(v: np.ndarray) -> str:
    v = v[np.isfinite(v)]
    if not len(v):
        return "    (none)            "
    return " ".join(f"{np.percentile(v, p):5.2f}" for p in (10, 50, 90, 99))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--songs", nargs="*", help="e.g. R/1 W/14 (default: every corpus song)")
    ap.add_argument("--worst", type=int, default=4,
                    help="songs with the most closed beats whose periodicity is compared")
    ap.add_argument("--hold", type=float, default=0.25,
                    help="the periodicity a long hold would keep the gate open at")
    a = ap.parse_args()
    root = Path(a.data) / "choreonet"
    if not root.is_dir():
        print(f"skip: {root} not found")
        return 0
    model = load_model(default_model_path())
    names = a.songs or [f"{p.parent.name}/{p.stem}" for p in
                        sorted((root / "music").glob("*/*.mp3"))
                        if (root / "beats" / p.parent.name / f"{p.stem}.beats").is_file()]
    print(f"{len(names)} corpus songs played as live (512-sample blocks, read-ahead 0, style "
          f"classified), from {LOCKED_S:g} s; F of the beat messages and of the tracker's beats")
    print(f"{'song':8s}{'closed':>8s}{'F sent':>8s}{'tracker F: closed':>19s}{'open':>7s}"
          f"{'if open':>9s}")
    res = {}
    for name in names:
        st, pid = name.split("/")
        ref, _ = read_beats(root / "beats" / st / f"{pid}.beats")
        r = res[name] = song(model, root / "music" / st / f"{pid}.mp3", ref)
        print(f"{name:8s}{100 * r['share']:7.1f}%{r['f_sent']:8.1f}{r['f_closed']:19.1f}"
              f"{r['f_open']:7.1f}{r['if_open']:9.1f}", flush=True)
    fs = np.array([r["f_sent"] for r in res.values()])
    fo = np.array([r["if_open"] for r in res.values()])
    print(f"mean F of the messages {np.mean(fs):.2f}; with every closed span danced at the "
          f"tracker's F there {np.mean(fo):.2f}")
    en = [ends(r) for r in res.values()]
    print(f"the songs' ends: {sum(e['tail'] for e in en)} messages after the last annotated "
          f"beat; mean F without them {np.mean([e['no_tail'] for e in en]):.2f}; held back "
          f"where the last 1.5 s have little onset flux {np.mean([e['flux'] for e in en]):.2f}, "
          f"where no beat was tracked for 2 intervals {np.mean([e['beats'] for e in en]):.2f}")
    worst = sorted(res, key=lambda k: -res[k]["share"])[:a.worst]
    print(f"\nbeat activation periodicity, best lag, percentiles 10/50/90/99, every 0.5 s; "
          f"windows {', '.join(f'{w:g}' for w in WINDOWS_S)} s")
    for name in worst:
        p = periodicity(res[name]["y"], [s for s in res[name]["spans"] if s[0] >= LOCKED_S])
        print(f"  {name + ' (gate closed)':34s}" + " | ".join(pct(p[w]) for w in WINDOWS_S),
              flush=True)
    for cls, clips in nonmusic(quick=False).items():
        if cls == "sine tone":
            continue  # no onsets: no activation to speak of
        ps = [periodicity(y) for y in clips.values()]
        print(f"  {cls:34s}" + " | ".join(pct(np.concatenate([p[w] for p in ps]))
                                          for w in WINDOWS_S), flush=True)
    talk = [next(iter(nonmusic(quick=True)[c].values())) for c in
            ("speech in a room", "applause in a room")]
    after: dict[float, list] = {w: [] for w in WINDOWS_S}
    for name in res:
        y = res[name]["y"][30 * SR:60 * SR]
        for other in talk:
            x = np.concatenate([y, other[:20 * SR]])
            for w, v in periodicity(x, ends=True).items():
                t, r = v
                late = np.flatnonzero(t > len(y) / SR)
                k = next((i for i in late if (r[i:] < a.hold).all()), None)
                after[w].append(t[k] - len(y) / SR if k is not None else np.inf)
    print(f"\nmusic ({len(res)} songs, 30 s of each) into speech or applause in a room: "
          f"the periodicity stays < {a.hold:g} from, s after the music stops (median, max):")
    print("  " + ", ".join(f"{w:g}-s window {np.median(v):.1f} ({np.max(v):.1f})"
                           for w, v in after.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
