"""CPU share of the whole ``livedance live`` process, measured with ``/usr/bin/time``.

    OPENBLAS_NUM_THREADS=1 python bench/live_cpu.py [--song FILE] [--seconds 120]
        [--block 512] [--read-ahead 0] [--repeat 1] [--against DIR]

Runs, one after the other in the same run, each under ``/usr/bin/time -v``:

* ``startup``: ``livedance live SONG --no-audio --quiet --block B --duration 0.05`` — the
  imports, the model, the engine and a few blocks: what every run pays once;
* ``paced input``: the song decoded and paced at real time by
  :class:`livedance.audio.live.ReplayAsLive` in ``B``-sample blocks, the blocks thrown away —
  the input path alone (a sound card's input costs less: nothing to decode);
* ``live``: ``livedance live SONG --no-audio --quiet --block B --read-ahead R --duration S``
  — the whole process, no window, no sink, as in a room at ``--read-ahead 0``.

Each line gives user + system CPU over the wall time (the share of one core); ``live``
also without its startup (``(cpu - cpu_startup) / (wall - wall_startup)``: what a night
costs per second once running).  The checkout's own package is run (``python -m livedance``
from the repository root); ``--against DIR`` runs ``startup`` and ``live`` with another
checkout's package too (e.g. ``git worktree add /tmp/before main``), in the same run.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PACED = """
import sys
from livedance.audio.live import ReplayAsLive
src = ReplayAsLive(sys.argv[1], 22050, int(sys.argv[2]), realtime=True)
for b in src.blocks(duration=float(sys.argv[3])):
    pass
"""


def timed(cmd: list[str], root: Path = ROOT) -> dict:
    """Run ``cmd`` in checkout ``root`` under ``/usr/bin/time -v``: user, sys and wall
    seconds, peak RSS MB."""
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run(["/usr/bin/time", "-v", *cmd], cwd=root, env=env, capture_output=True,
                       text=True)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")

    def field(name: str) -> str:
        return re.search(rf"{re.escape(name)}: (.+)", r.stderr).group(1).strip()

    wall = 0.0
    for part in field("Elapsed (wall clock) time (h:mm:ss or m:ss)").split(":"):
        wall = 60.0 * wall + float(part)
    return {"user": float(field("User time (seconds)")),
            "sys": float(field("System time (seconds)")), "wall": wall,
            "rss": float(field("Maximum resident set size (kbytes)")) / 1024.0,
            "out": r.stdout.strip().splitlines()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    data = Path(os.environ.get("LIVEDANCE_SHARED", "/work/shared/data"))
    ap.add_argument("--song", default=str(data / "choreonet" / "music" / "C" / "1.mp3"))
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--block", type=int, default=512)
    ap.add_argument("--read-ahead", type=float, default=0.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--against", help="another checkout, run the same way (e.g. main's)")
    a = ap.parse_args()
    if not Path(a.song).exists():
        print(f"skip: {a.song} not found")
        return 0
    py = sys.executable
    live = [py, "-m", "livedance", "live", a.song, "--no-audio", "--quiet",
            "--block", str(a.block)]
    print(f"{a.song}, {a.block}-sample blocks, {a.seconds:g} s, read-ahead {a.read_ahead:g} s; "
          f"share of one core = (user + sys) / wall")
    roots = [("this checkout", ROOT)] + ([(a.against, Path(a.against))] if a.against else [])
    for _ in range(a.repeat):
        for label, root in roots:
            st = timed(live + ["--duration", "0.05"], root)
            pc = timed([py, "-c", PACED, a.song, str(a.block), str(a.seconds)], root)
            lv = timed(live + ["--read-ahead", str(a.read_ahead), "--duration", str(a.seconds)],
                       root)
            print(f"{label}:")
            for name, r in (("startup", st), ("paced input", pc), ("live", lv)):
                cpu = r["user"] + r["sys"]
                print(f"  {name:12s} user {r['user']:6.2f} s  sys {r['sys']:5.2f} s  wall "
                      f"{r['wall']:6.2f} s  {100 * cpu / r['wall']:5.1f} % of a core  "
                      f"(peak {r['rss']:.0f} MB)")
            run = (lv["user"] + lv["sys"] - st["user"] - st["sys"]) / (lv["wall"] - st["wall"])
            print(f"  live without its startup: {100 * run:.1f} % of a core; the paced input "
                  f"alone {100 * (pc['user'] + pc['sys']) / pc['wall']:.1f} %  (target <= 10 %)")
            print("  " + next((ln for ln in lv["out"] if ln.startswith("danced")), ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
