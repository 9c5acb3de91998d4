"""Where the dancer's accents land: the OSC beat messages against the music's beats.

    python bench/accents.py [--data ../shared/data] [--read-ahead 0 4] [--styles C R T W]
                            [--realtime SONG ...] [--no-lock | --lock A,B,TOL,HOLD]

Each corpus song is played as live through :class:`livedance.live.engine.LiveEngine` (style
classified, 60 fps) and its frames through the OSC sink, as ``livedance live`` does.  A beat
message rides on a frame, and the player sends frame ``i`` when the song reaches
``t0 + i / fps``, so the message arrives at that frame's time (plus the loopback's
microseconds).  Against the song's beats (the corpus' beat annotations), after the tracker has
locked (from 10 s on), per style:

* arrival error of each beat message (to the nearest reference beat): median and 95th
  percentile of its absolute value, and the signed median;
* accent F-measure (mir_eval, ±70 ms) of the messages against the reference beats;
* the same for the tracker's own beats (the baseline, same run): what the engine could reach
  if it emitted exactly the tracked beats;
* the gaps of about two beats in the tracker's beats (:func:`missed`: a beat let pass), and
  how many have an annotated beat at their middle;
* the floor of the annotations themselves (:func:`annotation_floor`): each reference beat
  predicted from the four annotated beats before it, as an online accent must be predicted;
  no causal predictor, however good its beats, does better than the annotations' own
  irregularity allows.

``--realtime SONG …`` also plays songs in real time with the wall clock through a real OSC
sink into a python-osc server, and measures arrival at the receiver (a check that the offline
figure is what a receiver sees).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import mir_eval  # noqa: E402
from _clock import DEFAULT_LOCK, add_lock_options, describe, lock_of  # noqa: E402

from livedance.audio.io import load_audio  # noqa: E402
from livedance.data.beatfile import read_beats  # noqa: E402
from livedance.learn.modelfile import default_model_path, load_model  # noqa: E402
from livedance.live.engine import SR, LiveEngine  # noqa: E402

LOCKED_S = 10.0


def errors(times: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Signed distance (s) of each of ``times`` to its nearest reference beat."""
    if not len(times) or not len(ref):
        return np.zeros(0)
    k = np.clip(np.searchsorted(ref, times), 1, len(ref) - 1)
    left, right = ref[k - 1], ref[k]
    near = np.where(np.abs(times - left) <= np.abs(times - right), left, right)
    return times - near


def score(times: np.ndarray, ref: np.ndarray, t_end: float) -> dict:
    """Errors and F-measure of event ``times`` against ``ref`` within [LOCKED_S, t_end)."""
    r = ref[(ref >= LOCKED_S) & (ref < t_end)]
    e = times[(times >= LOCKED_S - 0.2) & (times < t_end)]
    err = errors(e, r)
    f = mir_eval.beat.f_measure(r, e, 0.07) if len(r) and len(e) else 0.0
    return {"err": err, "f": 100.0 * f}


def annotation_floor(ref: np.ndarray, t_end: float, n: int = 4) -> np.ndarray:
    """Signed error (s) of each reference beat's prediction from the ``n`` annotated beats
    before it (the least-squares line through them, extrapolated one beat), from
    :data:`LOCKED_S` on: what a causal predictor that knew every past beat exactly would
    score against these annotations — the floor their own irregularity (and their 10-ms
    grid) puts under any online accent."""
    r = ref[ref < t_end]
    if len(r) <= n:
        return np.zeros(0)
    win = np.lib.stride_tricks.sliding_window_view(r[:-1], n)  # (m, n) beats before each
    x = np.arange(n) - (n - 1) / 2.0
    slope = (win * x).sum(axis=1) / (x * x).sum()
    pred = win.mean(axis=1) + slope * (n - (n - 1) / 2.0)
    err = r[n:] - pred
    return err[r[n:] >= LOCKED_S]


def missed(tracked: np.ndarray, ref: np.ndarray) -> tuple[int, int]:
    """Gaps of the tracker's beats of 1.7-2.3 times the median of the 8 intervals before
    them (a beat let pass), and how many have an annotated beat within 70 ms of their
    middle."""
    gaps = hits = 0
    for i in range(8, len(tracked) - 1):
        P = float(np.median(np.diff(tracked[i - 8:i + 1])))
        if 1.7 * P <= tracked[i + 1] - tracked[i] <= 2.3 * P:
            gaps += 1
            mid = 0.5 * (tracked[i] + tracked[i + 1])
            hits += bool(len(ref)) and float(np.min(np.abs(ref - mid))) <= 0.07
    return gaps, hits


def played(model, path: Path, read_ahead: float = 0.0, block: int = 512,
           lock: tuple | None = DEFAULT_LOCK) -> tuple[list, np.ndarray, np.ndarray]:
    """One song played as live (style classified, 60 fps, ``block``-sample blocks): its
    frames, the tracker's beats (s) and the audio at :data:`SR`."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        y, _ = load_audio(path, sr=SR, allow_truncated=True)
    eng = LiveEngine(model, fps=60.0, read_ahead=read_ahead, lock=lock)
    frames = []
    for i in range(0, len(y), block):
        frames += eng.process_online(y[i:i + block])
    frames += eng.finish()
    tracked = np.asarray(eng.beats).copy()
    eng.close()
    return frames, tracked, y


def offline(model, path: Path, ref: np.ndarray, read_ahead: float, block: int,
            lock: tuple | None = DEFAULT_LOCK) -> tuple:
    """Beat-message arrival times (the frame times that carry a beat start) and the tracker's
    beats for one song played as live."""
    frames, tracked, y = played(model, path, read_ahead, block, lock)
    sent = np.array([f.time_s for f in frames if f.beat_start is not None])
    return sent, tracked, len(y) / SR


def realtime(model, path: Path, ref: np.ndarray) -> dict:
    """Play ``path`` as live in real time (wall clock) into a python-osc server."""
    from pythonosc.dispatcher import Dispatcher
    from pythonosc.osc_server import ThreadingOSCUDPServer

    from livedance.audio.live import ReplayAsLive
    from livedance.live.source import EngineSource
    from livedance.sinks.osc import OscSink
    from livedance.sinks.player import Player, WallClock

    got: list[float] = []
    disp = Dispatcher()
    disp.map("/livedance/beat", lambda *a: got.append(time.perf_counter()))
    srv = ThreadingOSCUDPServer(("127.0.0.1", 0), disp)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    eng = LiveEngine(model, fps=60.0, read_ahead=4.0, threaded=True)
    src = ReplayAsLive(str(path), SR, 2048, realtime=False)
    source = EngineSource(eng, src.blocks())
    source.frame(0)
    clock = WallClock(0.0)
    sink = OscSink("127.0.0.1", srv.server_address[1], skeleton=eng.skeleton)
    player = Player(source, [sink], clock)
    t0 = [None]

    class Start:
        every_frame, name = False, "start"

        def __enter__(self):
            return self

        def __exit__(self, *a):
            pass

        def send(self, f):
            if t0[0] is None:
                t0[0] = time.perf_counter() - f.time_s

    player.sinks.insert(0, Start())
    try:
        player.run()
    finally:
        eng.close()
        srv.shutdown()
    arr = np.array(got) - t0[0]
    return score(arr, ref, 1e9)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--read-ahead", type=float, nargs="*", default=[0.0, 4.0])
    ap.add_argument("--styles", nargs="*", default=["C", "R", "T", "W"])
    ap.add_argument("--block", type=int, default=512)
    ap.add_argument("--realtime", nargs="*", default=[], help="songs (e.g. C/1) to play live")
    add_lock_options(ap)
    a = ap.parse_args()
    lock = lock_of(a)
    root = Path(a.data) / "choreonet"
    if not root.is_dir():
        print(f"skip: {root} not found")
        return 0
    model = load_model(default_model_path())
    for ra in a.read_ahead:
        print(f"\nread-ahead {ra:g} s, {a.block}-sample blocks, 60 fps, dance clock: "
              f"{describe(lock)}; errors after {LOCKED_S:g} s")
        print(f"{'style':6s}{'songs':>6s}{'|err| med':>11s}{'p95':>7s}{'signed':>8s}{'F':>7s}"
              f"   tracker: {'|err| med':>9s}{'p95':>7s}{'F':>7s}"
              f"   floor: {'|err| med':>9s}{'p95':>7s}")
        allm, allt, fm, ft, allf = [], [], [], [], []
        n_gaps = n_hits = 0
        for st in a.styles:
            errs, terrs, fs, tfs, floors = [], [], [], [], []
            for p in sorted((root / "music" / st).glob("*.mp3")):
                bp = root / "beats" / st / f"{p.stem}.beats"
                if not bp.is_file():
                    continue
                ref, _ = read_beats(bp)
                sent, tracked, dur = offline(model, p, ref, ra, a.block, lock)
                m, t = score(sent, ref, dur), score(tracked, ref, dur)
                g, h = missed(tracked, ref)
                n_gaps, n_hits = n_gaps + g, n_hits + h
                errs.append(m["err"])
                terrs.append(t["err"])
                floors.append(annotation_floor(ref, dur))
                fs.append(m["f"])
                tfs.append(t["f"])
            if not errs:
                continue
            e, te, fe = np.concatenate(errs), np.concatenate(terrs), np.concatenate(floors)
            allm.append(e)
            allt.append(te)
            allf.append(fe)
            fm += fs
            ft += tfs
            print(f"{st:6s}{len(fs):6d}{1e3 * np.median(np.abs(e)):9.1f}ms"
                  f"{1e3 * np.percentile(np.abs(e), 95):7.0f}{1e3 * np.median(e):+8.1f}"
                  f"{np.mean(fs):7.1f}   {1e3 * np.median(np.abs(te)):16.1f}"
                  f"{1e3 * np.percentile(np.abs(te), 95):7.0f}{np.mean(tfs):7.1f}"
                  f"   {1e3 * np.median(np.abs(fe)):14.1f}"
                  f"{1e3 * np.percentile(np.abs(fe), 95):7.0f}", flush=True)
        e, te, fe = np.concatenate(allm), np.concatenate(allt), np.concatenate(allf)
        print(f"{'all':6s}{len(fm):6d}{1e3 * np.median(np.abs(e)):9.1f}ms"
              f"{1e3 * np.percentile(np.abs(e), 95):7.0f}{1e3 * np.median(e):+8.1f}"
              f"{np.mean(fm):7.1f}   {1e3 * np.median(np.abs(te)):16.1f}"
              f"{1e3 * np.percentile(np.abs(te), 95):7.0f}{np.mean(ft):7.1f}"
              f"   {1e3 * np.median(np.abs(fe)):14.1f}{1e3 * np.percentile(np.abs(fe), 95):7.0f}")
        print(f"messages/tracker |err| median ratio: "
              f"{np.median(np.abs(e)) / max(np.median(np.abs(te)), 1e-9):.2f}")
        print(f"mean accent F of the {len(fm)} songs: {np.mean(fm):.2f} (the tracker's "
              f"{np.mean(ft):.2f}); gaps of about two beats in the tracker's beats (1.7-2.3 "
              f"times the 8 intervals before): {n_gaps}, {n_hits} with an annotated beat at "
              f"their middle")
    for song in a.realtime:
        st, pid = song.split("/")
        ref, _ = read_beats(root / "beats" / st / f"{pid}.beats")
        r = realtime(model, root / "music" / st / f"{pid}.mp3", ref)
        print(f"real time {song}: |err| median {1e3 * np.median(np.abs(r['err'])):.1f} ms, "
              f"p95 {1e3 * np.percentile(np.abs(r['err']), 95):.0f} ms, F {r['f']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
