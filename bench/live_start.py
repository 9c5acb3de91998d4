"""How soon the live dancer first steps after the music starts (issue 17 part 1).

Every shared clip (the GTZAN beat clips and the ChoreoNet songs, the first ``--seconds`` of
each) is played as live after 2 s of silence through ``LiveEngine.process_online`` in
512-sample blocks, read-ahead 0, no style given.  The start is the first frame with a figure,
counted from the music's first sample; the style danced there and 10 s later is compared
with the clip's style (ChoreoNet only, whose style is known).

The baseline, in the same run: the same engine without the provisional style (its
``StyleWatch.provisional_beats`` set beyond reach), so the first full style window decides,
as before.  Ratios: now / baseline.

    python bench/live_start.py [--data ../shared/data] [--seconds 25] [--every N]
        [--corpus-only] [--detail] [--no-baseline]

``--detail`` prints, per clip, where the first step's time went: the music gate's opening,
the first beats, the provisional style, the beat the dance was placed from and its first
beat.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from livedance.audio.io import load_audio  # noqa: E402
from livedance.learn.modelfile import default_model_path, load_model  # noqa: E402
from livedance.live.engine import SR, LiveEngine  # noqa: E402

SILENCE = 2.0


def clips(data: Path, limit: int | None, only_corpus: bool = False
          ) -> list[tuple[str, Path, str]]:
    out = []
    if not only_corpus:
        for f in sorted((data / "beats" / "gtzan").glob("*.flac")):
            out.append((f"gtzan/{f.stem}", f, ""))
    for f in sorted((data / "choreonet" / "music").glob("*/*.mp3")):
        out.append((f"choreonet/{f.parent.name}/{f.stem}", f, f.parent.name))
    return out[::limit] if limit else out


def where(eng: LiveEngine) -> str:
    """Where the first step's time went (s from the music's onset): the music gate's opening,
    the section's first and ``provisional_beats``-th beat, the provisional style, the beat the
    dance was placed from, its first beat, and the beats between them."""
    secs = [s for s in eng.sections if np.isfinite(s.music_from)]
    if not secs or not eng.dances:
        return "no dance"
    s, d = secs[0], eng.dances[0]
    b = eng.beats[(eng.beats >= s.heard_from) & (eng.beats <= s.end)]
    k = eng.watch.provisional_beats
    prov = [t for t, _ in eng.watch.switches]
    dl = eng.danced.log  # the beats the dance is placed on
    t_ref = float(dl.t[d.ref_beat - dl.first])
    t_start = float(dl.t[d.start_beat - dl.first]) \
        if d.start_beat - dl.first < len(dl.t) else float("nan")
    return (f"gate {s.music_from - SILENCE:4.1f}  beat1 {b[0] - SILENCE:4.1f}  "
            f"beat{k} {b[k - 1] - SILENCE if len(b) >= k else np.nan:4.1f}  "
            f"style {prov[0] - SILENCE if prov else np.nan:4.1f}  "
            f"ref {t_ref - SILENCE:4.1f}  start {t_start - SILENCE:4.1f}  "
            f"(+{d.start_beat - d.ref_beat} beats, meter {d.meter}, "
            f"{float(dl.bpm[d.ref_beat]):.0f} BPM)")


def first_step(model, y: np.ndarray, baseline: bool, style: str = "", detail: bool = False
               ) -> tuple[float, str, str, float]:
    eng = LiveEngine(model, fps=30)
    if baseline:
        eng.watch.provisional_beats = 10 ** 9
    frames = []
    for i in range(0, len(y), 512):
        frames += eng.process_online(y[i:i + 512])
    frames += eng.finish()
    on = [f for f in frames if f.label]
    music = [f for f in frames if f.time_s >= SILENCE]
    right = sum(bool(f.label) and f.style == style for f in music) / max(len(music), 1)
    if detail:
        print("   ", where(eng), flush=True)
    if not on:
        return float("inf"), "", "", right
    t0 = on[0].time_s - SILENCE
    later = [f for f in on if f.time_s >= on[0].time_s + 10.0]
    return t0, on[0].style, later[0].style if later else "", right


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--seconds", type=float, default=25.0)
    ap.add_argument("--every", dest="limit", type=int, default=None,
                    help="every N-th clip only (a quicker sample)")
    ap.add_argument("--corpus-only", action="store_true", help="the ChoreoNet songs only")
    ap.add_argument("--detail", action="store_true",
                    help="where each clip's first step went (gate, beats, style, bar line)")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the engine without the provisional style (quicker)")
    a = ap.parse_args()
    if not a.data.is_dir():
        print(f"skip: {a.data} not found")
        return 0
    model = load_model(default_model_path())
    rows = []
    t_start = time.time()
    for name, path, style in clips(a.data, a.limit, a.corpus_only):
        x, _ = load_audio(path, sr=SR, duration=a.seconds)
        y = np.concatenate([np.zeros(int(SILENCE * SR), np.float32), x])
        now = first_step(model, y, baseline=False, style=style, detail=a.detail)
        base = now if a.no_baseline else first_step(model, y, baseline=True, style=style)
        rows.append((name, style, now, base))
        print(f"{name:28s} now {now[0]:5.1f} s ({now[1] or '-'}/{now[2] or '-'})   "
              f"baseline {base[0]:5.1f} s ({base[1] or '-'}/{base[2] or '-'})", flush=True)
    for group in ("gtzan", "choreonet", ""):
        sel = [r for r in rows if r[0].startswith(group)]
        if not sel:
            continue
        now = np.array([r[2][0] for r in sel])
        base = np.array([r[3][0] for r in sel])
        label = group or "all"
        never_n, never_b = int(np.isinf(now).sum()), int(np.isinf(base).sum())
        fn, fb = now[np.isfinite(now)], base[np.isfinite(base)]
        print(f"{label:10s} first step after the music's onset: now median "
              f"{np.median(fn):.1f} s, p90 {np.percentile(fn, 90):.1f} s (never {never_n}); "
              f"baseline median {np.median(fb):.1f} s, p90 {np.percentile(fb, 90):.1f} s "
              f"(never {never_b}); ratio of medians {np.median(fn) / np.median(fb):.2f}")
    styled = [r for r in rows if r[1]]
    if styled:
        for k, what in ((1, "at the first step"), (2, "10 s later")):
            n_ok = sum(r[2][k] == r[1] for r in styled)
            b_ok = sum(r[3][k] == r[1] for r in styled)
            print(f"choreonet style right {what}: now {n_ok}/{len(styled)}, "
                  f"baseline {b_ok}/{len(styled)}")
        sn = np.mean([r[2][3] for r in styled])
        sb = np.mean([r[3][3] for r in styled])
        print(f"choreonet share of the music's time danced in its style: now {100 * sn:.1f} %, "
              f"baseline {100 * sb:.1f} %, ratio {sn / max(sb, 1e-9):.2f}")
    print(f"({len(rows)} clips, {time.time() - t_start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
