"""Training time and model size on the shared ChoreoNet corpus.

    python bench/learn_train.py [--data ../shared/data]

Runs ``livedance train`` twice: with an empty feature cache (cold: decodes every mp3) and with
the cache filled (warm).  Prints wall and CPU seconds, the 1-minute load average (the machine
is shared: wall time depends on it), the model size and the ratio of the whole training to the
audio-feature extraction alone (the baseline measured in the same run).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(cmd: list[str], env: dict) -> tuple[float, float, str]:
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.time()
    out = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
    wall = time.time() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if out.returncode:
        print(out.stderr)
        raise SystemExit(out.returncode)
    return wall, cpu, out.stdout.strip().splitlines()[-1]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    a = ap.parse_args()
    corpus = Path(a.data) / "choreonet"
    if not corpus.is_dir():
        print(f"skip: {corpus} not found")
        return 0
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, LIVEDANCE_CACHE=str(Path(tmp) / "cache"), OMP_NUM_THREADS="1",
                   PYTHONPATH=str(ROOT))
        feat_cmd = [py, "-c", "import sys, warnings; warnings.simplefilter('ignore');"
                    "from livedance.data.choreonet import load_performances as L;"
                    "from livedance.learn.model import prepare_songs as P;"
                    f"P(L({str(corpus)!r}), n_jobs=2); print('features done')"]
        wf, cf, _ = run(feat_cmd, env)
        print(f"baseline: audio features of the corpus, cold cache: {wf:.1f} s wall, "
              f"{cf:.1f} s CPU (load {os.getloadavg()[0]:.1f})")
        env2 = dict(env, LIVEDANCE_CACHE=str(Path(tmp) / "cache2"))
        model = Path(tmp) / "m.ldm"
        train = [py, "-m", "livedance", "train", str(corpus), "-o", str(model), "--force"]
        wc, cc, line = run(train, env2)
        print(f"train, cold cache: {wc:.1f} s wall, {cc:.1f} s CPU "
              f"(load {os.getloadavg()[0]:.1f}); ratio to feature baseline {wc / wf:.2f}")
        ww, cw, line = run(train, env2)
        print(f"train, warm cache: {ww:.1f} s wall, {cw:.1f} s CPU "
              f"(load {os.getloadavg()[0]:.1f}); ratio to feature baseline {ww / wf:.2f}")
        print(line)
        print(f"model size {model.stat().st_size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
