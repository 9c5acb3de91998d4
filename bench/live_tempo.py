"""The thesis' second demo scenario (§5.3) on real music: slow the song down, then speed it up,
and see whether the live dancer keeps the beat.

    python bench/live_tempo.py [--data ../shared/data] [--pieces C/1 C/5 R/3 T/2]
                               [--fit-beats K] [--ease S] [--no-lock | --lock A,B,TOL,HOLD]

Each piece is played as a turntable would: at its own speed for 40 s, slowed to 0.85 over 10 s,
held there 30 s, sped to 1.12 over 10 s and held to the end (tempo and pitch change together).
The live engine (style given, no read-ahead, as in a room) dances to it block by block; at every
reference beat (the corpus' machine beats, moved with the warp) the dance clock should read a
whole beat.  Printed per stretch of the profile: the share of reference beats where the clock is
within 0.1 beat of a whole beat, and the median error in ms — for the warped piece and for the
same piece at its own speed (the baseline, same run, same music in each stretch).  "On tempo"
is the share of output frames where the dancer's speed (the dance clock's rate) is within 10 %
of the music's tempo (the reference beats' local rate).  ``--fit-beats``/``--ease`` set
the engine's clock parameters (defaults: the engine's).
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

from _clock import add_lock_options, describe, lock_of  # noqa: E402

from livedance.live.engine import SR, LiveEngine  # noqa: E402

#: (name, start, end) of the stretches, in output seconds
STRETCHES = (("steady 1.00", 10, 40), ("ramp down", 40, 50), ("slow 0.85", 55, 80),
             ("ramp up", 80, 90), ("fast 1.12", 95, 1e9))


def speed_profile(t: np.ndarray) -> np.ndarray:
    """Playback speed at output times ``t`` (s)."""
    return np.interp(t, [0, 40, 50, 80, 90, 1e9], [1.0, 1.0, 0.85, 0.85, 1.12, 1.12])


def warp(y: np.ndarray, sr: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``y`` played with :func:`speed_profile`: the output, and the map from output time to
    source time (sampled every 10 ms) as ``(t_out, t_src)``."""
    dur = len(y) / sr
    t_out = np.arange(0, 2 * dur, 0.01)
    t_src = np.concatenate([[0], np.cumsum(speed_profile(t_out[:-1]) * 0.01)])
    keep = t_src < dur - 0.01
    t_out, t_src = t_out[keep], t_src[keep]
    n = int(t_out[-1] * sr)
    pos = np.interp(np.arange(n) / sr, t_out, t_src) * sr
    i = np.floor(pos).astype(int)
    w = (pos - i).astype(np.float32)
    i = np.minimum(i, len(y) - 2)
    return (1 - w) * y[i] + w * y[i + 1], t_out, t_src


def clock_errors(y: np.ndarray, ref: np.ndarray, model, style: str, ease: float | None,
                 fit_beats: int, lock: tuple | None, block: int = 2048):
    """Dance-clock error (beats, signed) and local beat period (s) at each reference beat, and
    per output frame its time and the clock's rate relative to the reference tempo."""
    kw = {"fit_beats": fit_beats, "lock": lock}
    if ease is not None:
        kw["ease"] = ease
    eng = LiveEngine(model, fps=60, style=style, read_ahead=0.0, **kw)
    frames = []
    for k in range(0, len(y), block):
        frames += eng.process_online(y[k:k + block])
    frames += eng.finish()
    t = np.array([f.time_s for f in frames])
    c = np.array([f.beat if f.has_beat else np.nan for f in frames])
    at = np.interp(ref, t, c, left=np.nan, right=np.nan)
    err = at - np.round(at)
    period = np.gradient(ref)
    ok = np.isfinite(c)
    rate = np.full(len(t), np.nan)
    if ok.sum() > 2:
        rate[ok] = np.gradient(c[ok], t[ok])
    ref_rate = np.interp(t, ref, 1.0 / period, left=np.nan, right=np.nan)
    return err, period, t, rate / ref_rate


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--pieces", nargs="*", default=["C/1", "C/5", "R/3", "T/2"])
    ap.add_argument("--fit-beats", type=int, help="beats in the clock's line fit")
    ap.add_argument("--ease", type=float, help="seconds the clock takes to catch up")
    add_lock_options(ap)
    a = ap.parse_args()
    lock = lock_of(a)
    fit = a.fit_beats or inspect.signature(LiveEngine).parameters["fit_beats"].default
    print(f"dance clock: {describe(lock)}"
          f" (past the last beat without a loop: the line through the last {fit} beats), ease "
          f"{a.ease if a.ease is not None else 'default'}")
    root = Path(a.data) / "choreonet"
    if not root.is_dir():
        print(f"skip: {root} not found")
        return 0
    from livedance.audio.io import load_audio
    from livedance.data.beatfile import read_beats
    from livedance.learn.modelfile import default_model_path, load_model

    model = load_model(default_model_path())
    rows: dict[str, dict[str, list]] = {"warped": {}, "own speed": {}}
    for piece in a.pieces:
        style, pid = piece.split("/")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            y, _ = load_audio(root / "music" / style / f"{pid}.mp3", sr=SR, allow_truncated=True)
        beats, _ = read_beats(root / "beats" / style / f"{pid}.beats")
        yw, t_out, t_src = warp(y, SR)
        ref_w = np.interp(beats, t_src, t_out, right=np.nan)
        ref_w = ref_w[np.isfinite(ref_w)]
        err_w, per_w, tf_w, rel_w = clock_errors(yw, ref_w, model, style, a.ease, fit, lock)
        err_o, per_o, tf_o, rel_o = clock_errors(y, beats, model, style, a.ease, fit, lock)
        src_of_w = np.interp(ref_w, t_out, t_src)
        for name, lo, hi in STRETCHES:
            on = (ref_w >= lo) & (ref_w < min(hi, t_out[-1] - 5))
            if not on.any():
                continue
            # the same music at its own speed: the source span of this stretch
            s_lo, s_hi = src_of_w[on].min(), src_of_w[on].max()
            on_o = (beats >= s_lo) & (beats <= s_hi)
            fw = (tf_w >= ref_w[on].min()) & (tf_w <= ref_w[on].max())
            fo = (tf_o >= s_lo) & (tf_o <= s_hi)
            rows["warped"].setdefault(name, []).append((err_w[on], per_w[on], rel_w[fw]))
            rows["own speed"].setdefault(name, []).append((err_o[on_o], per_o[on_o], rel_o[fo]))
        print(f"{piece}: {len(ref_w)} beats warped ({t_out[-1]:.0f} s), {len(beats)} at own speed",
              flush=True)
    print(f"\n{'':14s}{'warped':>29s}{'own speed (baseline)':>32s}")
    print(f"{'stretch':14s}{'in 0.1 beat':>12s}{'median ms':>10s}{'on tempo':>10s}"
          f"{'in 0.1 beat':>14s}{'median ms':>10s}{'on tempo':>10s}{'ratio':>8s}")
    for name, _, _ in STRETCHES:
        out = []
        for kind in ("warped", "own speed"):
            parts = rows[kind].get(name, [])
            if not parts:
                out.append((np.nan, np.nan, np.nan))
                continue
            e = np.concatenate([p[0] for p in parts])
            per = np.concatenate([p[1] for p in parts])
            rel = np.concatenate([p[2] for p in parts])
            ok = np.isfinite(e)
            share = np.mean(np.abs(e[ok]) < 0.1)
            ms = 1000 * np.median(np.abs(e[ok]) * per[ok])
            fin = np.isfinite(rel)
            wob = np.mean(np.abs(rel[fin] - 1.0) < 0.1) if fin.any() else np.nan
            out.append((share, ms, wob))
        (sw, mw, ww), (so, mo, wo) = out
        print(f"{name:14s}{100 * sw:11.1f}%{mw:10.0f}{100 * ww:9.0f}%{100 * so:13.1f}%{mo:10.0f}"
              f"{100 * wo:9.0f}%{sw / so if so else np.nan:8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
