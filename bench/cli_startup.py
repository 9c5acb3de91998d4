"""How long ``livedance --help`` takes, for source trees compared in the same run.

    python bench/cli_startup.py [--repeat 7] [TREE ...]

Each TREE is a livedance source tree (default: this one); for each the script runs, ``repeat``
times interleaved (the machine is shared and noisy: the minimum is the figure), with
``PYTHONPATH=TREE``:

* ``python -X importtime -m livedance --help``: the import time the interpreter reports (the
  cumulative times of its top-level entries) beyond that of ``python -c pass``;
* ``livedance --help`` (the console script), wall time, and ``livedance render --help`` (the
  command module with the most imports);
* ``python -c "import livedance.cli; livedance.cli.build_parser()"``: every command module
  imported, i.e. what ``--help`` would cost if the command modules were imported to build it.

Prints one line per tree and measure with the minimum and the median, and the ratio of each
tree's minimum to the first tree's.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def _env(tree: Path) -> dict:
    return dict(os.environ, PYTHONPATH=str(tree))


def _imports(cmd: list[str], tree: Path) -> float:
    r = subprocess.run([sys.executable, "-X", "importtime", *cmd], env=_env(tree),
                       capture_output=True, text=True, cwd="/")
    total = 0
    for line in r.stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| (\S.*)$", line)
        if m:
            total += int(m.group(1))  # top-level entries: their cumulative time
    return total / 1e6


def import_time(tree: Path) -> float:
    """Seconds of imports in ``python -X importtime -m livedance --help`` beyond those of a bare
    interpreter (``-c pass``)."""
    return _imports(["-m", "livedance", "--help"], tree) - _imports(["-c", "pass"], tree)


def wall(cmd: list[str], tree: Path) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, env=_env(tree), capture_output=True, cwd="/", check=True)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trees", nargs="*", type=Path, default=[HERE])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    script = shutil.which("livedance") or "livedance"
    measures = {
        "importtime -m livedance --help": lambda t: import_time(t),
        "livedance --help (wall)": lambda t: wall([script, "--help"], t),
        "livedance render --help (wall)": lambda t: wall([script, "render", "--help"], t),
        "build_parser() with every command (wall)": lambda t: wall(
            [sys.executable, "-c", "import livedance.cli as c; c.build_parser()"], t),
    }
    got = {(t, m): [] for t in args.trees for m in measures}
    for _ in range(args.repeat):
        for m, f in measures.items():
            for t in args.trees:  # interleaved, so load changes hit every tree alike
                got[(t, m)].append(f(t))
    for m in measures:
        base = min(got[(args.trees[0], m)])
        for t in args.trees:
            v = got[(t, m)]
            print(f"{m:42s} {str(t):28s} min {min(v):6.3f} s  median {statistics.median(v):6.3f}"
                  f" s  ratio {min(v) / base:5.2f}")
    print(f"({args.repeat} runs each, interleaved; load average {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
