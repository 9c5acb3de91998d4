"""Closing the loop: figure takes captured by ``livedance capture`` become a manifest corpus that
``livedance corpus info``, ``train`` and ``render`` use end to end.

Needs the rendered takes of bench/capture.py (``--condition``, default ``noisy``: sensor noise
and H.264 at CRF 23 from 4 webcam-like views; ``bench/capture.py --tune`` renders them).  For each
take it runs ``livedance capture track`` (the CLI) to a joint-set C3D, then measures how the
capture error reaches the skeleton: the joint-set solver (:mod:`livedance.corpus.joints`) on
the recovered markers against the same solver on the true markers (joint positions after
forward kinematics, mm; joint angles, degrees), and the joint-set solve of the true markers
against the corpus' Plug-in-Gait solve of the full 41 markers (what the smaller marker set
itself costs).  Then it writes ``corpus.json`` with four ChoreoNet performances (their music and
beats, the first figures of each, cha-cha C-1/C-2 and rumba R-10/R-11) whose takes are the
captured C3D files (``"markers": "joints"``), and runs

    livedance corpus info DIR
    livedance train DIR -o DIR/model.ldm
    livedance render <rumba song> -o DIR/dance.mp4 --model DIR/model.ldm --duration 12

Run: ``python bench/capture_corpus.py [--data ../shared/data] [--out out/capture]
[--condition noisy]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from capture import FPS, take_intervals  # noqa: E402

from livedance.corpus.joints import (  # noqa: E402
    joint_markers_from_plug_in_gait,
    solve_joint_capture,
    solve_joint_markers,
)
from livedance.data.c3d import MarkerData, read_c3d  # noqa: E402
from livedance.motion.mocap import solve  # noqa: E402

#: (dance, number of leading figures used): every figure of these has a captured take.
PERFORMANCES = [("C", 1, 4), ("C", 5, 2), ("R", 2, 4), ("R", 8, 4)]
#: The takes those figures name (rendered and tracked by bench/capture.py).
TAKES = ["C-1-1", "C-1-2", "C-2-1", "C-2-2", "R-10-1", "R-11-1"]


def livedance(*args, timeout=3600) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "livedance", *map(str, args)]
    print("$ livedance " + " ".join(map(str, args)), flush=True)
    t0 = time.time()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=timeout)
    print(r.stdout.rstrip())
    if r.returncode:
        print(r.stderr.rstrip())
        raise SystemExit(f"failed ({r.returncode})")
    print(f"  ({time.time() - t0:.1f} s)")
    return r


def resample(x: np.ndarray, n_out: int, rate_in: float) -> np.ndarray:
    t = np.arange(n_out) / FPS * rate_in
    i = np.minimum(np.floor(t).astype(int), len(x) - 2)
    w = (t - i).reshape(-1, *([1] * (x.ndim - 1)))
    return x[i] * (1 - w) + x[i + 1] * w


def skeleton_errors(take: str, recovered_c3d: Path, intervals: dict) -> dict:
    """FK joint positions and joint angles: recovered joint set vs true joint set, and true
    joint set vs the Plug-in-Gait solve, at the video frames."""
    f, a, b, _ = intervals[take]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = read_c3d(f)
        rec = solve_joint_capture(recovered_c3d)
    seg = MarkerData(full.labels, full.xyz[a:b], full.fps, full.source)
    pig = solve(seg)
    true_j = solve_joint_markers(joint_markers_from_plug_in_gait(seg))
    n = len(rec.angles)
    fk_true = resample(true_j.skeleton.fk(true_j.angles), n, full.fps)
    fk_pig = resample(pig.skeleton.fk(pig.angles), n, full.fps)
    ang_true = resample(true_j.angles, n, full.fps)
    fk_rec = rec.skeleton.fk(rec.angles)
    # positions are in livedance's Y-up frame; the clip was re-centred for rendering, so
    # compare after removing each solve's mean root offset
    def centred(p):
        return p - p[:, :1].mean(axis=0, keepdims=True)

    e_rec = np.linalg.norm(centred(fk_rec) - centred(fk_true), axis=-1)
    e_set = np.linalg.norm(centred(fk_true) - centred(fk_pig), axis=-1)
    d_ang = np.degrees(np.abs(np.angle(np.exp(1j * (rec.angles[:, 3:] - ang_true[:, 3:])))))
    return {"joint_mm_recovered": float(np.sqrt(np.mean(e_rec ** 2)) * 1000),
            "joint_mm_markerset": float(np.sqrt(np.mean(e_set ** 2)) * 1000),
            "angle_deg_recovered": float(np.sqrt(np.mean(d_ang ** 2))),
            "angle_deg_median": float(np.median(d_ang))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=os.environ.get(
        "LIVEDANCE_SHARED", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--out", default=str(ROOT / "out" / "capture"))
    ap.add_argument("--condition", default="noisy")
    args = ap.parse_args()
    root = Path(args.data) / "choreonet"
    if not (root / "movement_interval.csv").exists():
        print(f"skip: {root} not found")
        return 0
    src = Path(args.out) / args.condition
    missing = [t for t in TAKES if not (src / t / "labels.json").exists()]
    if missing:
        print(f"skip: run bench/capture.py --takes {','.join(TAKES)} --conditions "
              f"{args.condition} first (missing {', '.join(missing)})")
        return 0
    intervals = take_intervals(root)
    corpus = Path(args.out) / f"corpus-{args.condition}"
    (corpus / "takes").mkdir(parents=True, exist_ok=True)
    errs = {}
    for t in TAKES:
        d = src / t
        vids = sorted(str(p) for p in d.glob("cam[0-9]*.*"))
        out = corpus / "takes" / f"{t}.c3d"
        livedance("capture", "track", *vids, "--calib", d / "cams.yaml", "--labels",
                  d / "labels.json", "-o", out, "--marker-radius", "25", "--force")
        errs[t] = skeleton_errors(t, out, intervals)
        print(f"{t}: skeleton joints {errs[t]['joint_mm_recovered']:.1f} mm RMS from the true "
              f"joint set ({errs[t]['joint_mm_markerset']:.1f} mm joint set vs Plug-in-Gait), "
              f"joint angles {errs[t]['angle_deg_recovered']:.1f} deg RMS (median "
              f"{errs[t]['angle_deg_median']:.1f})")
    perfs, used = [], set()
    for style, dance, k in PERFORMANCES:
        doc = next(x for x in json.loads((root / "choreography" / f"{style}.json").read_text())
                   if x["dance_id"] == dance)
        figs = []
        for mv, beats in list(zip(doc["movements"], doc["durations"]))[:k]:
            label = "-".join(mv.split("-")[:2])
            figs.append({"label": label, "beats": int(beats), "take": mv})
            used.add(mv)
        perfs.append({"id": f"{style}-{dance}", "style": style,
                      "audio": str(root / "music" / style / f"{dance}.mp3"),
                      "beats": str(root / "beats" / style / f"{dance}.beats"),
                      "start_time": doc["start_pos"] / 25.0, "figures": figs})
    takes = [{"label": "-".join(t.split("-")[:2]), "take": t, "file": f"takes/{t}.c3d",
              "markers": "joints", "beats": intervals[t][3]} for t in TAKES]
    assert used <= set(TAKES), used - set(TAKES)
    manifest = {"livedance_corpus": 1, "name": f"captured-{args.condition}",
                "performances": perfs, "takes": takes}
    (corpus / "corpus.json").write_text(json.dumps(manifest, indent=1) + "\n")
    print(f"{corpus / 'corpus.json'}: {len(perfs)} performances, {len(takes)} captured takes")
    livedance("corpus", "info", corpus)
    model = corpus / "model.ldm"
    livedance("train", corpus, "-o", model, "--force")
    song = root / "music" / "R" / "2.mp3"
    livedance("render", song, "-o", corpus / "dance.mp4", "--model", model, "--style", "R",
              "--start", 20, "--duration", 12, "--size", "640x360", "--force")
    print()
    print("| take | skeleton joints vs true joint set (mm RMS) | joint set vs Plug-in-Gait "
          "(mm RMS) | joint angles (deg RMS / median) |")
    print("|---|---|---|---|")
    for t, e in errs.items():
        print(f"| {t} | {e['joint_mm_recovered']:.1f} | {e['joint_mm_markerset']:.1f} | "
              f"{e['angle_deg_recovered']:.1f} / {e['angle_deg_median']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
