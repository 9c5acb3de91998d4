"""A whole night through the live engine: cost and memory per 10 minutes, and the dance at the
end against a fresh engine's.

    OPENBLAS_NUM_THREADS=1 python bench/soak.py [--hours 6] [--block 512] [--report 600]
        [--data ../shared/data] [--style C]

The corpus songs are played back to back with 2-s pauses (a set that loops until ``--hours``
of audio), fed block by block through :class:`livedance.live.engine.LiveEngine` (style
classified and re-checked, no read-ahead, as in a room).  Every ``--report`` seconds of audio it
prints the engine's CPU time per second of audio (× real time), the process's resident memory
and the values the engine keeps (:func:`livedance.history.footprint`: every history's rows,
every list's items); at the end the first and the last hour against each other (targets: the
last hour's cost ≤ 1.1 × the first's, memory growth ≤ 20 MB).  The baseline of the cost is the
engine's own first hour, in the same run.

Then the piece that starts near the last hour's start is fed alone to a fresh engine, after
the same pause (8.5 s: the piece is placed so that the long run's level hops and output frames
fall where the fresh engine's do, :data:`GRID`; the pause before the piece ahead of it is
longer): its frames from the piece's start (in the pause the long run still dances out the
piece ahead) are matched by time with the long run's, and the figures, styles, bar positions,
beat positions (up to the night's beat count) and the joint angles are compared — all but the
root's place and heading on the floor, which a long run carries over from the dances before.

The cost per second of audio moves with the load of a shared machine (other jobs, the
caches they share); ``--reference`` times a fresh engine on the first seconds of the first
song at every row, and the night's cost relative to it is the figure that load does not move.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from livedance.audio.io import load_audio  # noqa: E402
from livedance.history import footprint  # noqa: E402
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
            out.append(y.astype(np.float32))
    return out


#: samples of the grid a compared piece is placed on: whole level-gate hops (256 samples) and
#: whole output frames at 60 fps (367.5 samples), so that the long run's hops and frames fall
#: where a fresh engine's do (8.53 s)
GRID = 256 * 735


def programme(tracks: list[np.ndarray], seconds: float, pause: float, at_s: float):
    """A set of ``seconds`` looping over ``tracks`` with ``pause`` s of silence before each
    piece; the piece starting nearest ``at_s`` is placed :data:`GRID` samples after a grid
    point (the pause before the piece ahead of it is lengthened).  Returns ``(start sample,
    track index)`` of each piece, the total samples and the index of the placed piece."""
    gap = int(pause * SR)
    at, k, out, placed = 0, 0, [], None
    while at < seconds * SR:
        nxt = at + gap + len(tracks[k % len(tracks)])  # where this piece would end
        if placed is None and nxt + GRID >= at_s * SR:
            # this one ends on a grid point, the next starts one GRID of silence after it
            at = max(at + gap, -(-nxt // GRID) * GRID - len(tracks[k % len(tracks)]))
            out.append((at, k % len(tracks)))
            at += len(tracks[k % len(tracks)])
            placed = len(out)
            out.append((at + GRID, (k + 1) % len(tracks)))
            at += GRID + len(tracks[(k + 1) % len(tracks)])
            k += 2
            continue
        at += gap
        out.append((at, k % len(tracks)))
        at += len(tracks[k % len(tracks)])
        k += 1
    return out, at, placed


class Light(NamedTuple):
    """What :func:`compare` reads of a frame (a whole frame, with its joints' world
    rotations, is 4 kB)."""

    time_s: float
    label: str
    style: str
    beat_in_bar: int
    has_beat: bool
    beat: float
    angles: np.ndarray


class Kept:
    """The frames of ``(t0, t1)`` s at ``fps``, in arrays made (and written) before the night
    starts, so that keeping them does not show as the night's memory growth."""

    def __init__(self, t0: float, t1: float, fps: float, n_dof: int):
        self.t0, self.fps = t0, fps
        n = int(np.ceil((t1 - t0) * fps)) + 2
        self.t = np.full(n, np.nan)
        self.angles = np.full((n, n_dof), np.nan)
        self.beat = np.full(n, np.nan)
        self.bib = np.zeros(n, dtype=np.int64)
        self.has_beat = np.zeros(n, dtype=bool)
        self.label = np.full(n, "", dtype=object)
        self.style = np.full(n, "", dtype=object)

    def add(self, f) -> None:
        i = int(round((f.time_s - self.t0) * self.fps))
        if 0 <= i < len(self.t):
            self.t[i], self.angles[i], self.beat[i] = f.time_s, f.angles, f.beat
            self.bib[i], self.has_beat[i] = f.beat_in_bar, f.has_beat
            self.label[i], self.style[i] = f.label, f.style

    def frames(self) -> list[Light]:
        return [Light(float(self.t[i]), self.label[i], self.style[i], int(self.bib[i]),
                      bool(self.has_beat[i]), float(self.beat[i]), self.angles[i])
                for i in np.flatnonzero(np.isfinite(self.t))]


def reference(eng: LiveEngine, y: np.ndarray, block: int) -> float:
    """CPU seconds of a fresh engine (``eng`` reset) over ``y``: the machine's speed now."""
    eng.reset()
    c = time.process_time()
    for i in range(0, len(y), block):
        eng.process_online(y[i:i + block])
    return time.process_time() - c


def feed(eng: LiveEngine, tracks, plan, total: int, block: int, report: float,
         keep: tuple[float, float] = (0.0, 0.0), ref: LiveEngine | None = None,
         ref_y: np.ndarray | None = None):
    """Feed the programme block by block; every ``report`` s of audio print a row.

    Returns the rows ``(audio s, engine CPU s over the row, resident MB, values the engine
    keeps, CPU s of the reference)`` and the frames whose times lie in ``keep = (from, to)``
    s (only those: the frames of a night would be the largest thing in memory).  With
    ``ref``, each row also times that engine, reset, over ``ref_y`` (:func:`reference`): a
    shared machine's speed changes over hours, and the night's cost relative to it does
    not."""
    rows = []
    kept_frames = Kept(keep[0], keep[1], eng.fps, eng.skeleton.n_dof)
    per = int(report * SR)
    pos, nxt, blocks = 0, per, 0
    c_last = time.process_time()
    cursor = 0
    for start, k in list(plan) + [(total, None)]:
        pieces = [np.zeros(start - cursor, np.float32)]
        if k is not None:
            pieces.append(tracks[k])
        for seg in pieces:
            for i in range(0, len(seg), block):
                b = seg[i:i + block]
                out = eng.process_online(b)
                blocks += 1
                if out and out[-1].time_s >= keep[0] and out[0].time_s < keep[1]:
                    for f in out:
                        if keep[0] <= f.time_s < keep[1]:
                            kept_frames.add(f)
                pos += len(b)
                if pos >= nxt:
                    c = time.process_time()
                    held = footprint(eng, skip=(eng.model, eng.generator))
                    kept = sum(h.size for h in held.values())
                    r = reference(ref, ref_y, block) if ref is not None else float("nan")
                    rows.append((pos / SR, c - c_last, rss_mb(), kept, r))
                    nxt += per
                    speed = report / max(rows[-1][1], 1e-9)
                    rel = "" if ref is None else \
                        f"  reference {len(ref_y) / SR / r:5.1f} x: relative cost " \
                        f"{(rows[-1][1] / report) / (r * SR / len(ref_y)):.3f}"
                    print(f"{pos / SR / 60:6.0f} min  {speed:6.1f} x real time  "
                          f"{rows[-1][2]:7.1f} MB  {kept:8d} values kept{rel}  "
                          f"({blocks} blocks)", flush=True)
                    c_last = time.process_time()  # the walk and the reference are not its
        cursor = start + (len(tracks[k]) if k is not None else 0)
    for f in eng.finish():
        if keep[0] <= f.time_s < keep[1]:
            kept_frames.add(f)
    return rows, kept_frames.frames()


def compare(long: list, ref: list, off: float, start: float = 0.0) -> dict:
    """The long run's frames of a piece against a fresh engine's (times shifted by
    ``off``), from the fresh engine's time ``start`` (the piece's: in the pause before it
    the long run is still dancing out the piece ahead of it): frames matched by time, the
    share with the same figure, style and bar position, the beat offset (the long run counts
    beats from the night's start: a whole number) and how far the beat positions and the
    joint angles (all but the root's place and heading on the floor, which a long run carries
    over from the dances before) differ."""
    by_t = {round((f.time_s - off) * 1e3): f for f in long}
    ref = [r for r in ref if r.time_s >= start]
    pairs = [(by_t[round(r.time_s * 1e3)], r) for r in ref if round(r.time_s * 1e3) in by_t]
    del by_t
    n = len(pairs)
    same = sum(x.label == r.label and x.style == r.style and x.beat_in_bar == r.beat_in_bar
               and x.has_beat == r.has_beat for x, r in pairs)
    both = [(x.beat, r.beat) for x, r in pairs if x.has_beat and r.has_beat]
    shift = float(np.median([a - b for a, b in both])) if both else 0.0
    dbeat = max((abs(a - b - shift) for a, b in both), default=0.0)
    body = np.r_[1, 4:len(ref[0].angles)] if ref else np.zeros(0, int)  # root height, joints
    d = [float(np.max(np.abs(x.angles[body] - r.angles[body]))) for x, r in pairs]
    return {"frames": n, "of": len(ref), "same": same, "shift": shift, "dbeat": dbeat,
            "dang": max(d, default=0.0), "nbody": sum(v <= 1e-6 for v in d),
            "danced": sum(bool(r.label) for r in ref)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", type=float, default=6.0)
    ap.add_argument("--block", type=int, default=512)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--report", type=float, default=600.0, help="seconds of audio per row")
    ap.add_argument("--pause", type=float, default=2.0)
    ap.add_argument("--style", help="dance this style (default: classified, re-checked)")
    ap.add_argument("--reference", type=float, default=10.0,
                    help="seconds of the first song a fresh engine is timed on at every row "
                         "(the machine's speed then; 0: none)")
    a = ap.parse_args()
    data = Path(a.data)
    if not (data / "choreonet" / "music").is_dir():
        print(f"skip: {data / 'choreonet' / 'music'} not found")
        return 0
    model = load_model(default_model_path())
    tracks = songs(data)
    # the piece starting near the last hour's start, for the comparison with a fresh engine
    t_cmp = max(0.0, a.hours * 3600.0 - 3600.0)
    plan, total, j = programme(tracks, a.hours * 3600.0, a.pause, t_cmp)
    s_cmp, k_cmp = plan[j]
    print(f"{len(tracks)} songs, {len(plan)} pieces, {total / SR / 3600:.2f} h of audio, "
          f"{a.block}-sample blocks; compare the piece at {s_cmp / SR / 60:.1f} min")
    eng = LiveEngine(model, fps=60.0, style=a.style)
    y = np.concatenate([np.zeros(GRID, np.float32), tracks[k_cmp]])
    off = (s_cmp - GRID) / SR  # the pause before the compared piece starts here
    ref_eng = LiveEngine(model, fps=60.0, style=a.style) if a.reference > 0 else None
    ref_y = tracks[0][: int(a.reference * SR)]
    rows, frames = feed(eng, tracks, plan, total, a.block, a.report,
                        keep=(off, off + len(y) / SR), ref=ref_eng, ref_y=ref_y)
    t = np.array([r[0] for r in rows])
    cpu = np.array([r[1] for r in rows])
    mem = np.array([r[2] for r in rows])
    kept = np.array([r[3] for r in rows])
    first, last = t <= 3600.0 + 1e-6, t > t[-1] - 3600.0 + 1e-6
    ratio = (cpu[last].sum() / last.sum()) / (cpu[first].sum() / first.sum())
    print(f"\ncost: first hour {a.report * first.sum() / cpu[first].sum():.1f} x real time, "
          f"last hour {a.report * last.sum() / cpu[last].sum():.1f} x; last/first CPU per "
          f"second of audio = {ratio:.3f} (target <= 1.1)")
    if ref_eng is not None:  # the same against the machine's speed at each row
        rel = cpu / np.array([r[4] for r in rows])
        print(f"cost relative to the reference (a fresh engine on {a.reference:g} s, timed at "
              f"every row): last/first hour = {rel[last].mean() / rel[first].mean():.3f}")
    print(f"memory: {mem[0]:.1f} MB after the first {a.report / 60:.0f} min, {mem[-1]:.1f} MB "
          f"at the end (peak of the rows {mem.max():.1f} MB): growth {mem[-1] - mem[0]:+.1f} MB "
          f"(target <= 20 MB)")
    print(f"values the engine keeps: {kept[0]} after the first {a.report / 60:.0f} min, "
          f"{kept[first].max()} at most in the first hour, {kept[last].max()} in the last")
    # the same piece after the same pause, fed alone to a fresh engine: in the blocks the
    # night cut it into (its start falls mid-block when GRID is an odd number of blocks),
    # then in blocks from its own start
    off_n = s_cmp - GRID
    phase = (-off_n) % a.block
    for cut in ([phase, 0] if phase else [0]):
        fresh = LiveEngine(model, fps=60.0, style=a.style)
        edges = [0] + list(range(cut or a.block, len(y), a.block)) + [len(y)]
        ref = []
        for i, j in zip(edges[:-1], edges[1:]):
            ref += fresh.process_online(y[i:j])
        ref += fresh.finish()
        c = compare(frames, ref, off, GRID / SR)
        how = "in the night's blocks" if cut == phase else \
            f"in blocks from its own start ({phase} samples off the night's)"
        print(f"the piece at {s_cmp / SR / 60:.1f} min ({len(tracks[k_cmp]) / SR:.0f} s) "
              f"against a fresh engine {how}: {c['frames']} of {c['of']} frames matched by "
              f"time ({c['danced']} danced), {c['same']} with the same figure, style and bar "
              f"position ({100 * c['same'] / max(c['frames'], 1):.1f} %), {c['nbody']} with "
              f"the same joint angles (within 1e-6 rad); beats counted {c['shift']:.0f} "
              f"further, beat positions within {c['dbeat']:.1e}; largest joint-angle "
              f"difference {c['dang']:.1e} rad (root place and heading excepted)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
