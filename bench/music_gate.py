"""The music gate: share of time gated as music per class, time to open and close, and cost.

    python bench/music_gate.py [--data /work/shared/data] [--quick] [--repeat 5] [--engine]
                               [--opening]

Music: the 30 GTZAN clips (``beats/gtzan``, 30 s) and the ChoreoNet songs
(``choreonet/music``, whole).  Non-music, made here (:mod:`livedance.audio.soundscape`): espeak-ng
speech (6 voices and rates, 30 s each), applause (claps at 3–80 per second), both as made
(digital silence between words and claps) and "in a room" (plus pink noise at -55 dBFS); pink
room noise at -40 dBFS; sine tones (110–3000 Hz).  Music + speech: every music clip's first
60 s with speech 10 dB below it (RMS).  Click tracks at 30 and 300 BPM (outside the 55–215 BPM
beat range) and 120 BPM are reported on their own.

Printed:

* per class, the share of time gated as music after the first 5 s of each clip (the windows
  are filling), duration-weighted, with the lowest and highest clip;
* from silence: when the gate first opens on each music clip (the clip starts the stream);
* fresh starts: every non-music clip cut into 6-s pieces, each fed as its own stream (as after
  a pause, when the engine resets the gate): in how many pieces the gate opened at all; with
  ``--engine`` the live engine on 10-s pieces of the speech and applause after 2 s of silence:
  how much it danced;
* transitions: non-music (10 s) → music (the clip's first 30 s) → non-music (10 s), every music
  clip with other non-music either side: time from the music's start to the gate's opening
  and from its end to the gate's closing (median, p90, max);
* with ``--opening`` (only that): from silence, when each of the gate's tests first holds on
  each music clip — activity, the salience over its threshold, the same at a stable lag that
  repeats, the comb — and when the gate opens (median, p90, max);
* cost per 512-sample block at 22050 Hz, CPU time, best of ``--repeat``, one core: the online
  beat tracker's front end (``OnsetFeatures``), the whole online tracker, the gate on the
  tracker's frames and activation (``MusicGate.process_frames``: what the live engine pays) and
  the gate alone with its own front end (``MusicGate.process_online``), with ratios measured in
  the same run.

The gate's thresholds were chosen on these same signals (the shared clips and the generated
non-music), so the shares are in-sample; no held-back data is used.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from livedance.audio import soundscape as ss  # noqa: E402
from livedance.audio.beats import OnlineBeatTracker  # noqa: E402
from livedance.audio.io import load_audio  # noqa: E402
from livedance.audio.musicgate import MusicGate, music_share  # noqa: E402
from livedance.audio.synth import click_track  # noqa: E402

SR = 22050
SKIP = 5.0  # s at the start of each clip left out of the shares
FRESH = 6.0  # s: the pieces of the fresh-start test
VOICES = [("en-us", 160), ("en-gb+f3", 130), ("de+m3", 190), ("fr+f2", 220), ("es", 150),
          ("it+m7", 175)]


def room(y: np.ndarray, seed: int) -> np.ndarray:
    """``y`` plus pink noise at -55 dBFS (a microphone in a quiet room)."""
    return (y + ss.pink_noise(len(y) / SR, -55.0, seed=seed)[:len(y)]).astype(np.float32)


def music_clips(data: Path, quick: bool) -> dict[str, np.ndarray]:
    clips = {}
    gt = sorted((data / "beats" / "gtzan").glob("*.flac"))
    cn = sorted((data / "choreonet" / "music").glob("*/*.mp3"))
    if quick:
        gt, cn = gt[::5], cn[::5]
    for f in gt:
        clips[f"gtzan/{f.stem}"] = load_audio(f, sr=SR)[0]
    for f in cn:
        clips[f"choreonet/{f.parent.name}/{f.stem}"] = load_audio(f, sr=SR,
                                                                 allow_truncated=True)[0]
    return clips


def nonmusic(quick: bool) -> dict[str, dict[str, np.ndarray]]:
    d = 30.0
    voices = VOICES[:2] if quick else VOICES
    rates = (3, 15) if quick else (3, 8, 15, 30, 80)
    c: dict[str, dict[str, np.ndarray]] = {
        "speech": {f"{v} {r} wpm": ss.speech(d, v, r, seed=i) for i, (v, r) in
                   enumerate(voices)},
        "applause": {f"{k} claps/s": ss.applause(d, k, seed=i) for i, k in enumerate(rates)},
    }
    c["speech in a room"] = {k: room(y, 100 + i) for i, (k, y) in enumerate(c["speech"].items())}
    c["applause in a room"] = {k: room(y, 200 + i)
                               for i, (k, y) in enumerate(c["applause"].items())}
    c["pink noise -40 dBFS"] = {f"seed {i}": ss.pink_noise(d, -40.0, seed=i) for i in range(3)}
    c["sine tone"] = {f"{f} Hz": ss.tone(d, f) for f in (110, 440, 1000, 3000)}
    return c


def shares(gate: MusicGate, clips: dict[str, np.ndarray]) -> tuple[dict, dict, dict]:
    """Per clip: share gated as music after SKIP s, its duration, and the first opening."""
    share, dur, first = {}, {}, {}
    for k, y in clips.items():
        dec = gate.process(y)
        share[k] = music_share(dec, SKIP)
        dur[k] = max(0.0, len(y) / SR - SKIP)
        op = dec["time"][dec["music"]]
        first[k] = float(op[0]) if len(op) else float("inf")
    return share, dur, first


def fresh_starts(gate: MusicGate, clips: dict[str, np.ndarray]) -> tuple[int, int, float]:
    """Each clip cut into ``FRESH``-s pieces, each fed as a new stream (the engine resets the
    gate at a section's start): pieces, pieces where the gate opened, seconds open."""
    n = opened = 0
    secs = 0.0
    step = int(FRESH * SR)
    for y in clips.values():
        for i in range(0, len(y) - step + 1, step):
            m = gate.process(y[i:i + step])["music"]
            n += 1
            opened += bool(m.any())
            secs += 0.1 * int(m.sum())
    return n, opened, secs


def engine_fresh(clips: dict[str, np.ndarray], pieces: int = 4) -> tuple[int, int, float, int]:
    """The live engine (shipped model, 30 fps) on the first ``pieces`` 10-s pieces of each
    clip, each after 2 s of silence (a section of its own): pieces, pieces danced, seconds
    danced, beat messages."""
    from livedance.learn.modelfile import default_model_path, load_model
    from livedance.live.engine import LiveEngine

    model = load_model(default_model_path())
    n = danced = beats = 0
    secs = 0.0
    for y in clips.values():
        for j in range(pieces):
            z = y[j * int(FRESH * SR):j * int(FRESH * SR) + 10 * SR]
            if len(z) < 10 * SR:
                break
            frames = LiveEngine(model, fps=30).process(
                np.concatenate([np.zeros(2 * SR, np.float32), z]))
            d = sum(bool(f.label) for f in frames) / 30.0
            n += 1
            danced += d > 0
            secs += d
            beats += sum(f.beat_start is not None for f in frames)
    return n, danced, secs, beats


def weighted(share: dict, dur: dict) -> float:
    w = np.array([dur[k] for k in share])
    return float(np.sum(w * np.array([share[k] for k in share])) / max(w.sum(), 1e-9))


def print_class(name: str, share: dict, dur: dict) -> None:
    lo = min(share, key=share.get)
    hi = max(share, key=share.get)
    print(f"  {name:22s} {100 * weighted(share, dur):5.1f} %  ({len(share)} clips, "
          f"{sum(dur.values()) / 60:5.1f} min; lowest {100 * share[lo]:5.1f} % {lo}, "
          f"highest {100 * share[hi]:5.1f} % {hi})")


def transitions(gate: MusicGate, music: dict, pool: list[np.ndarray]) -> tuple[list, list]:
    """Open and close latencies (s) of non-music → music (first 30 s) → non-music."""
    opens, closes = [], []
    for i, y in enumerate(music.values()):
        a = pool[i % len(pool)][:int(10 * SR)]
        b = pool[(7 * i + 3) % len(pool)][:int(10 * SR)]
        m = y[:30 * SR]
        t_on, t_off = len(a) / SR, (len(a) + len(m)) / SR
        dec = gate.process(np.concatenate([a, m, b]))
        t, g = dec["time"], dec["music"]
        op = t[(t >= t_on) & (t < t_off) & g]
        opens.append(float(op[0] - t_on) if len(op) else float("inf"))
        cl = t[(t >= t_off) & ~g]
        closes.append(float(cl[0] - t_off) if len(cl) else float("inf"))
    return opens, closes


def stats(v: list[float]) -> str:
    a = np.asarray(v)
    fin = a[np.isfinite(a)]
    never = len(a) - len(fin)
    if not len(fin):
        return f"never ({never} of {len(a)})"
    return (f"median {np.median(a):.1f} s, p90 {np.percentile(a, 90):.1f} s, "
            f"max {fin.max():.1f} s" + (f", never in {never} of {len(a)}" if never else ""))


def best_cpu(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def cost(y: np.ndarray, repeat: int) -> None:
    """CPU per 512-sample block of the tracker's front end, the tracker, the gate."""
    block = 512
    blocks = [y[i:i + block] for i in range(0, len(y), block)]
    tr = OnlineBeatTracker(SR)
    gate = MusicGate(SR)
    # the tracker's frames and activation, block by block, as the live engine sees them
    frames, acts = [], []
    for b in blocks:
        F = tr.onset.process_online(b)
        tr.process_frames(F)
        frames.append(F)
        acts.append(tr.last_activation)

    def front_end():
        tr.onset.reset()
        for b in blocks:
            tr.onset.process_online(b)

    def tracker():
        tr.reset()
        for b in blocks:
            tr.process_online(b)

    def gate_shared():
        gate.reset()
        for F, a in zip(frames, acts, strict=True):
            gate.process_frames(F, a)

    def gate_alone():
        gate.reset()
        for b in blocks:
            gate.process_online(b)

    n = len(blocks)
    us = {name: 1e6 * best_cpu(fn, repeat) / n for name, fn in
          [("front end", front_end), ("tracker", tracker), ("gate", gate_shared),
           ("gate alone", gate_alone)]}
    dur = block / SR * 1e6
    print(f"\ncost per 512-sample block ({dur / 1e3:.1f} ms of audio at {SR} Hz), CPU, best of "
          f"{repeat}, {len(y) / SR:.0f} s of music:")
    print(f"  tracker front end (OnsetFeatures)      {us['front end']:7.1f} us")
    print(f"  whole online beat tracker              {us['tracker']:7.1f} us")
    print(f"  gate on the tracker's frames           {us['gate']:7.1f} us   "
          f"= {us['gate'] / us['front end']:.3f} x the front end, "
          f"{us['gate'] / us['tracker']:.3f} x the tracker, "
          f"{100 * us['gate'] / dur:.2f} % of a core")
    print(f"  gate alone (own front end)             {us['gate alone']:7.1f} us   "
          f"= {us['gate alone'] / us['front end']:.3f} x the front end")


def opening(music: dict[str, np.ndarray], seconds: float = 20.0) -> None:
    """Where the gate's opening time goes, from silence: the first hop (s after the clip's
    start) at which each of the gate's tests holds (``MusicGate(trace=True)``)."""
    steps = (("activity (1 s of onset flux)", lambda tr: tr["active"]),
             ("salience >= its threshold",
              lambda tr: tr["active"] & (tr["salience"] >= tr["need"])),
             ("... at a stable lag that repeats", lambda tr: tr["by_salience"]),
             ("comb >= its threshold", lambda tr: tr["by_comb"]),
             ("the gate opens", lambda tr: tr["music"]))
    first = {name: [] for name, _ in steps}
    for y in music.values():
        g = MusicGate(SR, trace=True)
        g.process(y[:int(seconds * SR)])
        tr = g.traced()
        for name, test in steps:
            hit = np.flatnonzero(test(tr))
            first[name].append(float(tr["time"][hit[0]]) if len(hit) else float("inf"))
    print(f"where the opening goes, from silence ({len(music)} clips, their first {seconds:g} s; "
          "first hop each test holds):")
    for name, v in first.items():
        print(f"  {name:34s} {stats(v)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=os.environ.get("LIVEDANCE_SHARED", "/work/shared/data"))
    ap.add_argument("--quick", action="store_true", help="a fifth of the clips, fewer voices")
    ap.add_argument("--repeat", type=int, default=5, help="repeats of the cost measurement")
    ap.add_argument("--engine", action="store_true",
                    help="also run the live engine on the fresh non-music pieces (~2 min)")
    ap.add_argument("--opening", action="store_true",
                    help="only: where the opening time goes on the music clips, from silence")
    args = ap.parse_args(argv)
    data = Path(args.data)
    if args.opening:
        if not (data / "beats" / "gtzan").is_dir():
            print(f"skip: {data} has no beats/gtzan")
            return 0
        opening(music_clips(data, args.quick))
        return 0
    gate = MusicGate(SR)
    print(f"MusicGate: window {gate.window:g} s, comb window {gate.comb_window:g} s, open at "
          f"salience {gate.open_salience:g} or comb {gate.open_comb:g} for {gate.open_hops} "
          f"hops (repeat {gate.repeat_salience:g}), hold {gate.hold_salience:g}, close after "
          f"{gate.close_hops} hops (hop 0.1 s), {gate.min_bpm:g}-{gate.max_bpm:g} BPM")
    have = (data / "beats" / "gtzan").is_dir() and (data / "choreonet" / "music").is_dir()
    if not have:
        print(f"skip the music: {data} has no beats/gtzan and choreonet/music")
    t0 = time.time()
    music = music_clips(data, args.quick) if have else {}
    non = nonmusic(args.quick)
    print(f"\nshare of time gated as music (after the first {SKIP:g} s of each clip):")
    results = {}
    if music:
        gt = {k: v for k, v in music.items() if k.startswith("gtzan")}
        cn = {k: v for k, v in music.items() if k.startswith("choreonet")}
        for name, clips in (("music: GTZAN", gt), ("music: ChoreoNet", cn)):
            results[name] = shares(gate, clips)
            print_class(name, *results[name][:2])
        pool = [y for c in non["speech"].values() for y in [c]]
        mixed = {k: ss.mix(y[:60 * SR], pool[i % len(pool)], 10.0)
                 for i, (k, y) in enumerate(music.items())}
        results["music + speech at -10 dB"] = shares(gate, mixed)
        print_class("music + speech -10 dB", *results["music + speech at -10 dB"][:2])
    for name, clips in non.items():
        results[name] = shares(gate, clips)
        print_class(name, *results[name][:2])
    print(f"\nfresh starts (each non-music clip cut into {FRESH:g}-s pieces, each its own stream, "
          "as after a pause):")
    for name, clips in non.items():
        pieces, opened, secs = fresh_starts(gate, clips)
        print(f"  {name:22s} opened in {opened:2d} of {pieces:2d} pieces, "
              f"{secs:5.1f} s open in all")
    if args.engine:
        print("the live engine on 10-s pieces of them (every 6 s), each after 2 s of silence:")
        for name in ("speech", "speech in a room", "applause", "applause in a room"):
            n, d, secs, beats = engine_fresh(non[name])
            print(f"  {name:22s} danced in {d:2d} of {n:2d} pieces, {secs:5.1f} s in all, "
                  f"{beats} beat messages")
    clicks = {f"{b} BPM": click_track(b, 4, 30.0, sr=SR).y for b in (30, 120, 300)}
    sh, _, _ = shares(gate, clicks)
    print("  click tracks           " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in sh.items()))
    if music:
        first = [v for name in ("music: GTZAN", "music: ChoreoNet") for v in
                 results[name][2].values()]
        print(f"\nfrom silence (the clip starts the stream), first opening: {stats(first)}")
        pool = [y for name in ("speech", "applause in a room", "pink noise -40 dBFS",
                               "sine tone", "speech in a room")
                for y in non[name].values()]
        opens, closes = transitions(gate, music, pool)
        print(f"non-music -> music -> non-music ({len(opens)} clips):")
        print(f"  music starts -> gate opens:   {stats(opens)}")
        print(f"  music stops  -> gate closes:  {stats(closes)}")
    print(f"(signals and gate: {time.time() - t0:.0f} s wall)")
    y = next(iter(music.values()))[:30 * SR] if music else \
        click_track(120, 4, 30.0, sr=SR).y
    cost(y, args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
