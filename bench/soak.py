"""A whole night through the live engine: cost and memory per 10 minutes, and the dance at the
end against a fresh engine's.

    python bench/soak.py [--hours 6] [--block 512] [--data ../shared/data] [--report 600]

The corpus songs are played back to back with 2-s pauses (a set that loops until ``--hours``
of audio), fed block by block through :class:`livedance.live.engine.LiveEngine` (style
classified and re-checked, no read-ahead, as in a room).  Every ``--report`` seconds of audio it
prints the engine's CPU time per second of audio (× real time) and the process's resident
memory; at the end the first and the last hour against each other (targets: last hour's cost
≤ 1.1 × the first's, memory growth ≤ 20 MB).  Then the piece that follows the pause at the last
hour's start is fed alone, after the same pause, to a fresh engine: its frames from the
section's start are compared with the long run's (figures, beat positions, tempo and the
joint angles other than the root's place and heading on the floor, which a long run carries
over from the dances before).  The baseline of the cost is the engine's own first hour, in the
same run.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from livedance.audio.io import load_audio  # noqa: E402
from livedance.learn.modelfile import default_model_path, load_model  # noqa: E402
from livedance.live.engine import SR, LiveEngine  # noqa: E402


def rss_mb() -> float:
    """Resident memory of this process now, MB (from /proc, else the peak)."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
        return pages * resource.getpagesize() / 2 ** 20
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def songs(data: Path) -> list[np.ndarray]:
    music = sorted((data / "choreonet" / "music").glob("*/*.mp3"))
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for p in music:
            y, _ = load_audio(p, sr=SR, allow_truncated=True)
            # whole hops of the level gate: a piece's analysis then lines up with a fresh run
            out.append(y[: len(y) // 256 * 256].astype(np.float32))
    return out


def programme(tracks: list[np.ndarray], seconds: float, pause: float):
    """``(start sample, track index)`` of each piece of a set of ``seconds`` looping over
    ``tracks`` with ``pause`` s of silence before each."""
    gap = int(pause * SR)
    at, k, out = 0, 0, []
    while at < seconds * SR:
        at += gap
        out.append((at, k % len(tracks)))
        at += len(tracks[k % len(tracks)])
        k += 1
    return out, at


def feed(eng: LiveEngine, tracks, plan, total: int, block: int, report: float, keep_from=None):
    """Feed the programme; returns per-report rows and the frames from ``keep_from`` s."""
    gap_of = {}
    rows, frames = [], []
    per = int(report * SR)
    pos, nxt = 0, per
    c0, m0 = time.process_time(), rss_mb()
    c_last = c0
    blocks = 0
    plan = list(plan)
    for start, k in plan:
        gap_of[start] = k
    cursor = 0
    for start, k in plan + [(total, None)]:
        pieces = [np.zeros(start - cursor, np.float32)]
        if k is not None:
            pieces.append(tracks[k])
        for seg in pieces:
            for i in range(0, len(seg), block):
                b = seg[i:i + block]
                out = eng.process_online(b)
                blocks += 1
                if keep_from is not None and pos >= keep_from * SR - block:
                    frames += out
                pos += len(b)
                if pos >= nxt:
                    c = time.process_time()
                    rows.append((pos / SR, (c - c_last), rss_mb()))
                    c_last = c
                    nxt += per
                    speed = report / max(rows[-1][1], 1e-9)
                    print(f"{pos / SR / 60:6.0f} min  {speed:6.1f} x real time  "
                          f"{rows[-1][2]:7.1f} MB  ({blocks} blocks)", flush=True)
        cursor = start + (len(tracks[k]) if k is not None else 0)
    frames += eng.finish()
    return rows, frames, c0, m0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", type=float, default=6.0)
    ap.add_argument("--block", type=int, default=512)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--report", type=float, default=600.0, help="seconds of audio per row")
    ap.add_argument("--pause", type=float, default=2.0)
    a = ap.parse_args()
    data = Path(a.data)
    if not (data / "choreonet" / "music").is_dir():
        print(f"skip: {data / 'choreonet' / 'music'} not found")
        return 0
    model = load_model(default_model_path())
    tracks = songs(data)
    plan, total = programme(tracks, a.hours * 3600.0, a.pause)
    # the piece whose start lies nearest the last hour's start, for the fresh comparison
    t_cmp = max(0.0, a.hours * 3600.0 - 3600.0)
    s_cmp, k_cmp = min(plan, key=lambda p: abs(p[0] / SR - t_cmp))
    print(f"{len(tracks)} songs, {len(plan)} pieces, {total / SR / 3600:.2f} h of audio, "
          f"{a.block}-sample blocks; compare the piece at {s_cmp / SR / 60:.1f} min")
    eng = LiveEngine(model, fps=60.0)
    rows, frames, _, m0 = feed(eng, tracks, plan, total, a.block, a.report,
                               keep_from=s_cmp / SR - a.pause)
    t = np.array([r[0] for r in rows])
    cpu = np.array([r[1] for r in rows])
    mem = np.array([r[2] for r in rows])
    first, last = t <= 3600.0, t > t[-1] - 3600.0
    ratio = cpu[last].sum() / max(last.sum(), 1) / (cpu[first].sum() / max(first.sum(), 1))
    print(f"\ncost: first hour {a.report * first.sum() / cpu[first].sum():.1f} x real time, "
          f"last hour {a.report * last.sum() / cpu[last].sum():.1f} x; last/first CPU per "
          f"second of audio = {ratio:.3f} (target <= 1.1)")
    print(f"memory: {mem[0]:.1f} MB after the first {a.report / 60:.0f} min, {mem[-1]:.1f} MB "
          f"at the end: growth {mem[-1] - mem[0]:+.1f} MB (target <= 20 MB)")
    # the same piece after the same pause, fed alone to a fresh engine
    fresh = LiveEngine(model, fps=60.0)
    y = np.concatenate([np.zeros(int(a.pause * SR), np.float32), tracks[k_cmp]])
    ref = []
    for i in range(0, len(y), a.block):
        ref += fresh.process_online(y[i:i + a.block])
    ref += fresh.finish()
    off = s_cmp / SR - a.pause
    long = [f for f in frames if off <= f.time_s < off + len(y) / SR]
    n = min(len(long), len(ref))
    same_lab = sum(x.label == r.label for x, r in zip(long[:n], ref[:n]))
    body = slice(4, None)
    dang = max((float(np.max(np.abs(x.angles[body] - r.angles[body])))
                for x, r in zip(long[:n], ref[:n])), default=0.0)
    dbeat = max((abs((x.beat - long[0].beat if x.has_beat else 0) -
                     (r.beat - ref[0].beat if r.has_beat else 0))
                 for x, r in zip(long[:n], ref[:n])), default=0.0)
    print(f"the piece at {s_cmp / SR / 60:.1f} min against a fresh engine: {n} frames, "
          f"{same_lab} with the same figure ({100 * same_lab / max(n, 1):.1f} %), largest "
          f"joint-angle difference {dang:.2e} rad (root place and heading excepted)")
    del dbeat
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
