"""How long ``livedance abtest make`` takes for the thesis' layout (Table 6.3: 35 segments).

    python bench/abtest_make.py [CORPUS] [--out DIR] [--jobs N] [--segments-per-cell K]
                                [--seconds S] [--size WxH] [--fps F]

Builds the kit for Table 6.3 (original, best, likely, exchangeable, only transition; one
segment per diagonal cell and ``K`` = 3 per other cell, 35 segments, 70 clips) on the corpus
and prints the time of each step (analysis, choreography, rendering) with the video made per
second of wall time: the clips' total duration over the rendering time is the ratio to real
time (the baseline: playing the clips once).  With ``--segments-per-cell 1`` (15 segments)
a lower bound for 35 is extrapolated from the per-segment rendering time and the measured
analysis and choreography times, and the output says so.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from livedance.abtest.conditions import Cell, Table, table_6_3  # noqa: E402
from livedance.abtest.make import make_kit  # noqa: E402
from livedance.abtest.manifest import read_key  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("corpus", nargs="?",
                    default=str(Path(__file__).resolve().parents[2] / "shared/data/choreonet"))
    ap.add_argument("--out", help="kit folder (default: a temporary one, removed)")
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--segments-per-cell", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    t63 = table_6_3()
    k = args.segments_per_cell
    table = Table(t63.conditions, [Cell(c.a, c.b, 1 if c.diagonal else k) for c in t63.cells])
    tmp = None
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp()) / "kit"
    if not args.out:
        tmp = out.parent
    w, h = (int(v) for v in args.size.split("x"))
    t0 = time.perf_counter()
    try:
        res = make_kit([args.corpus], out, table, seconds=args.seconds, seed=args.seed,
                       size=(w, h), fps=args.fps, jobs=args.jobs, force=bool(args.out))
        wall = time.perf_counter() - t0
        key = read_key(out)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    t = res["timing"]
    video_s = 2 * sum(s["end_s"] - s["start_s"] for s in key["segments"])
    n = res["segments"]
    print(f"Table 6.3 with {k} segments per off-diagonal cell: {n} segments of ~"
          f"{args.seconds:g} s from {res['songs']} pieces, {res['clips']} clips "
          f"({video_s:.0f} s of video at {w}x{h}, {args.fps:g} fps), {res['jobs']} jobs")
    print(f"  analysis     {t['analyse_s']:7.1f} s  ({len(key['songs'])} pieces)")
    print(f"  choreography {t['choreograph_s']:7.1f} s")
    print(f"  rendering    {t['render_s']:7.1f} s  ({t['render_s'] / n:.1f} s per segment; "
          f"{video_s / t['render_s']:.2f}x real time)")
    print(f"  total        {t['total_s']:7.1f} s  (wall {wall:.1f} s)")
    if n != 35:
        est = t["analyse_s"] + t["choreograph_s"] + t["render_s"] / n * 35
        print(f"  extrapolated to 35 segments: at least {est:.0f} s (rendering scaled by 35/{n}; "
              f"analysis is per piece; choreography kept as measured, a lower bound since "
              f"more segments per piece need more of its scenario/seed decodes)")
    print(json.dumps({"segments": n, "jobs": res["jobs"], "video_s": round(video_s, 1),
                      **{k2: round(v, 1) for k2, v in t.items()}}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
