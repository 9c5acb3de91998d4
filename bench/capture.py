"""Validation of ``livedance capture`` (thesis §3.1) on rendered views of real marker data.

Real trajectories (ChoreoNet Vicon captures, reduced to the 17-marker joint set) are rendered as
coloured spheres on a capsule body from 4 (or 8) calibrated virtual cameras around a 4 m floor
(bench/_capture_render.py), under conditions of increasing trouble, encoded as video, then
tracked by :class:`livedance.capture.tracker.MarkerTracker` from first-frame labels (the true
projections of the markers visible then, clicked with +-1.5 px error).  Printed per condition:

* RMSE (mm) of the tracked 3D positions against the true trajectories over the frames the
  tracker saw (state tracked), its 95th percentile, and the RMSE over predicted frames;
* % of marker-frames lost (no position), % predicted, the longest predicted gap (s), % flagged
  (placed by the views but set aside by the segment-length check);
* frames/s of N views at 640x480 on one core (CPU time: decode + track), and the baseline
  measured in the same run on the same videos: decoding them and converting every whole frame
  to YCrCb (what tracking a colour would cost without search windows), as a ratio.

The tracker's parameters were chosen on the tuning takes (``--tune``: R-1-1, C-1-1, C-1-2, C-2-1,
C-2-2, R-10-1, R-11-1); the figures are on six held-out takes (tango T-4-1, T-12-1, T-16-2 from
two captures, cha-cha C-18-1, C-20-1 and rumba R-20-1 of another performer).

Run: ``python bench/capture.py [--data ../shared/data] [--out out/capture] [--conditions clean,..]
[--tune] [--no-checks]``.  Videos and the recovered C3D takes stay in ``--out``
(bench/capture_corpus.py builds a corpus from them); renders already there are reused (delete
them or pass ``--rerender`` after changing the renderer).  Each take's directory also gets
``per_marker.json`` (per marker: tracked RMSE, tracked frames more than 5 cm off, lost,
predicted and flagged frames).  ``--no-checks`` tracks without the segment-length check
(:mod:`livedance.capture.segments`) and the check of the labels' colours against their
surroundings (``max_surround``), the tracker before them, for a comparison in one run.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("LP_NUM_THREADS", "2")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _capture_render import (  # noqa: E402
    PAINTS,
    CaptureRenderer,
    Clip,
    Trouble,
    assign_colours,
    body_radii_scale,
    closest_pair,
    load_clip,
    ring_cameras,
    to_bgr8,
    view_lighting,
)

from livedance.capture.calib import write_calibration  # noqa: E402
from livedance.capture.io import write_take_c3d  # noqa: E402
from livedance.capture.labels import Labels, LabelSet, read_labels, write_labels  # noqa: E402
from livedance.capture.markers import JOINT_SET  # noqa: E402
from livedance.capture.tracker import LOST, PREDICTED, TRACKED, MarkerTracker  # noqa: E402
from livedance.capture.video import TakeVideos, open_take, read_frames, write_bgr_video  # noqa

FPS = 30.0
MARKER_RADIUS = 0.025
#: Held out: no parameter was chosen on these (tango from two captures, cha-cha and rumba of a
#: second performer).
TEST_TAKES = ["T-4-1", "T-12-1", "T-16-2", "C-18-1", "C-20-1", "R-20-1"]
#: The parameters were chosen on these (and bench/capture_corpus.py builds its corpus from the
#: cha-cha and rumba ones).
TUNE_TAKES = ["R-1-1", "C-1-1", "C-1-2", "C-2-1", "C-2-2", "R-10-1", "R-11-1"]
OCCLUDER_TAKE = "T-3-1"
#: ``--no-checks``: the tracker without the segment-length check and without the check of the
#: labels' colours against their surroundings.
BEFORE = {"segments": (), "max_surround": 1.0}

CONDITIONS = {
    "clean": Trouble(),
    "noisy": Trouble(noise=4.0, crf=23),
    "blurred": Trouble(blur_shutter=0.5),
    "lighting": Trouble(lighting=0.25),
    "h264-crf28": Trouble(crf=28),
    "mjpeg-q8": Trouble(codec="mjpeg", qscale=8),
    "occluded": Trouble(occluder=True),
    "similar-colour": Trouble(similar=True),
    "all-8-views": Trouble(noise=4.0, blur_shutter=0.5, lighting=0.25, crf=23, occluder=True,
                           similar=True),
    "all": Trouble(noise=4.0, blur_shutter=0.5, lighting=0.25, crf=23, occluder=True,
                   similar=True),
}


def take_intervals(root: Path) -> dict[str, tuple[Path, int, int, int]]:
    out = {}
    with open(root / "movement_interval.csv") as fh:
        for r in csv.DictReader(fh):
            f = root / "raw_c3d" / f"{r['c3d_file']}.c3d"
            out[r["movement_tag"]] = (f, int(float(r["start_frame"])),
                                      int(float(r["end_frame"])), int(r["beats"] or 0))
    return out


def visible_fraction(r: CaptureRenderer, v: int, body: np.ndarray, spheres: np.ndarray,
                     calib) -> np.ndarray:
    """Fraction of each marker's disc that is seen in view ``v`` (renders with and without it)."""
    base = r.render(v, body, spheres[:0])
    out = np.zeros(len(spheres))
    cam = calib[v]
    z = cam.to_camera(spheres[:, :3])[:, 2]
    for m in range(len(spheres)):
        img = r.render(v, body, spheres[m:m + 1])
        changed = np.abs(img - base).sum(-1) > 0.04
        area = np.pi * (cam.focal * MARKER_RADIUS / max(z[m], 0.1)) ** 2
        out[m] = changed.sum() / max(area, 1.0)
    return out


def render_take(r: CaptureRenderer, calib, clip: Clip, trouble: Trouble, out: Path,
                occluder: Clip | None, scale: np.ndarray, occ_scale: np.ndarray | None,
                colours: np.ndarray, seed: int) -> None:
    """Render and encode the N videos of a take (``cam<v>.mp4``, or ``.avi`` for MJPEG)."""
    n = int(np.floor(clip.duration * FPS)) + 1
    t = np.arange(n) / FPS
    gains = view_lighting(len(calib), trouble.lighting, seed=seed)
    ext = ".avi" if trouble.codec == "mjpeg" else ".mp4"
    for v in range(len(calib)):
        cv2.setRNGSeed(seed * 100 + v)

        def frames(v=v):
            for k in range(n):
                if trouble.blur_shutter > 0:
                    ts = t[k] + (np.linspace(-0.5, 0.5, trouble.blur_samples)
                                 * trouble.blur_shutter / FPS)
                else:
                    ts = np.array([t[k]])
                acc = None
                for tt in ts:
                    body = r.body(clip.joints_at(tt), clip.joint_names, scale)
                    if occluder is not None:
                        body = np.concatenate([body, occluder_body(r, clip, occluder, tt,
                                                                   occ_scale)])
                    img = r.render(v, body, r.spheres(clip.markers_at(tt), colours))
                    acc = img if acc is None else acc + img
                yield to_bgr8(acc / len(ts), gains[v], trouble.noise)

        write_bgr_video(out / f"cam{v}{ext}", frames(), fps=FPS, codec=trouble.codec,
                        crf=trouble.crf, qscale=trouble.qscale)


def occluder_body(r: CaptureRenderer, clip: Clip, occ: Clip, t: float, scale) -> np.ndarray:
    """A second, marker-less dancer circling the first at 0.85 m (one turn in 7 s)."""
    jt = occ.joints_at(t % occ.duration)
    centre = clip.joints_at(t)[0]
    a = 2 * np.pi * t / 7.0
    off = centre[:2] + 0.85 * np.array([np.cos(a), np.sin(a)]) - jt[0, :2]
    return r.body(jt + np.array([off[0], off[1], 0.0]), occ.joint_names, scale)


def first_labels(r, calib, clip, colours, scale, rng, occluder=None, occ_scale=None):
    """Labels a user would click: the markers' true pixels (+-1.5 px) in the views where at
    least 60 % of the marker shows, at the first frame (every 3rd tried) where each marker
    shows in two views."""
    for k in range(0, 60, 3):
        tt = k / FPS
        X = clip.markers_at(tt)
        body = r.body(clip.joints_at(tt), clip.joint_names, scale)
        if occluder is not None:
            body = np.concatenate([body, occluder_body(r, clip, occluder, tt, occ_scale)])
        sph = r.spheres(X, colours)
        vis = np.stack([visible_fraction(r, v, body, sph, calib) for v in range(len(calib))], 1)
        ok = vis >= 0.6
        if (ok.sum(axis=1) >= 2).all():
            pix = {}
            for m, name in enumerate(JOINT_SET):
                p = np.full((len(calib), 2), np.nan)
                for v in np.nonzero(ok[m])[0]:
                    p[v] = calib[v].project(X[m][None])[0] + rng.uniform(-1.5, 1.5, 2)
                pix[name] = p
            return Labels(list(JOINT_SET), [LabelSet(k, pix)], None, len(calib))
    raise RuntimeError(f"{clip.name}: no frame in the first 2 s where every marker shows twice")


def track(take: TakeVideos, calib, labels, **kw):
    """Track a take on one core; returns the result and the CPU seconds (decode + track)."""
    cv2.setNumThreads(1)
    tr = MarkerTracker(calib, labels, take.fps, marker_radius=MARKER_RADIUS, **kw)
    t0 = time.process_time()
    tr.reset()
    for imgs in take.frames(threads=1):
        tr.process_online(imgs)
    res = tr.finish()
    return res, time.process_time() - t0


def baseline_seconds(take: TakeVideos) -> float:
    """CPU seconds to decode the take's videos and convert every frame to YCrCb whole."""
    cv2.setNumThreads(1)
    t0 = time.process_time()
    for p in take.paths:
        for img in read_frames(p, threads=1):
            cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    return time.process_time() - t0


def metrics(res, truth: np.ndarray, f0: int) -> dict:
    s = res.state[f0:]
    X = res.xyz[f0:]
    T = truth[f0:len(res.xyz)]
    err = np.linalg.norm(X - T, axis=-1)
    tr = s == TRACKED
    pr = s == PREDICTED
    runs = [0]
    for m in range(s.shape[1]):
        cur = 0
        for v in s[:, m]:
            cur = cur + 1 if v == PREDICTED else 0
            runs.append(cur)
    return {"err_tracked": err[tr], "err_predicted": err[pr], "n": s.size,
            "lost": int((s == LOST).sum()), "predicted": int(pr.sum()),
            "longest_pred_frames": max(runs), "frames": len(s),
            "flagged": int(res.flagged[f0:].sum()),
            "per_marker": per_marker(res, err, f0)}


def per_marker(res, err: np.ndarray, f0: int) -> dict:
    """Per marker: tracked RMSE (mm), tracked frames more than 5 cm off, lost, predicted and
    flagged frames (for finding which markers make the figures)."""
    s = res.state[f0:]
    out = {}
    for m, name in enumerate(res.names):
        e = err[:, m][s[:, m] == TRACKED]
        out[name] = {"rmse_mm": round(float(np.sqrt(np.mean(e ** 2))) * 1000, 1) if len(e)
                     else None, "off_5cm": int(np.sum(e > 0.05)),
                     "lost": int(np.sum(s[:, m] == LOST)),
                     "predicted": int(np.sum(s[:, m] == PREDICTED)),
                     "flagged": int(res.flagged[f0:, m].sum())}
    return out


def summarise(parts: list[dict]) -> dict:
    et = np.concatenate([p["err_tracked"] for p in parts])
    ep = np.concatenate([p["err_predicted"] for p in parts])
    n = sum(p["n"] for p in parts)
    return {
        "rmse_mm": float(np.sqrt(np.mean(et ** 2)) * 1000) if len(et) else float("nan"),
        "p95_mm": float(np.percentile(et, 95) * 1000) if len(et) else float("nan"),
        "rmse_pred_mm": float(np.sqrt(np.mean(ep ** 2)) * 1000) if len(ep) else float("nan"),
        "lost_pct": 100.0 * sum(p["lost"] for p in parts) / n,
        "pred_pct": 100.0 * sum(p["predicted"] for p in parts) / n,
        "longest_pred_s": max(p["longest_pred_frames"] for p in parts) / FPS,
        "frames": sum(p["frames"] for p in parts),
        "flagged_pct": 100.0 * sum(p["flagged"] for p in parts) / n,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=os.environ.get(
        "LIVEDANCE_SHARED", str(Path(__file__).resolve().parents[2] / "shared" / "data")))
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "out" / "capture"))
    ap.add_argument("--conditions", default=",".join(CONDITIONS))
    ap.add_argument("--tune", action="store_true", help="run on the tuning take instead")
    ap.add_argument("--takes", help="comma-separated take names (default: the test takes)")
    ap.add_argument("--rerender", action="store_true", help="render videos even if present")
    ap.add_argument("--no-checks", action="store_true",
                    help="track without the segment-length check and the labels' colour "
                         "check (the tracker before them), to compare in the same run")
    args = ap.parse_args()
    root = Path(args.data) / "choreonet"
    if not (root / "movement_interval.csv").exists():
        print(f"skip: {root} not found")
        return 0
    intervals = take_intervals(root)
    names = (args.takes.split(",") if args.takes else TUNE_TAKES if args.tune else TEST_TAKES)
    clips = {n: load_clip(*intervals[n][:3], name=n) for n in names}
    occ_clip = load_clip(*intervals[OCCLUDER_TAKE][:3], name=OCCLUDER_TAKE)
    every = [load_clip(*intervals[n][:3], name=n) for n in TEST_TAKES + TUNE_TAKES]
    paints = assign_colours(every)
    i, j = closest_pair(every, paints)
    print("marker paints: " + ", ".join(f"{n} {p}" for n, p in zip(JOINT_SET, paints)))
    print(f"similar-colour condition: {JOINT_SET[j]} painted like {JOINT_SET[i]} "
          f"({paints[i]}, hue shifted slightly)")
    base_rgb = np.array([PAINTS[p] for p in paints])
    similar_rgb = base_rgb.copy()
    similar_rgb[j] = np.clip(base_rgb[i] * np.array([1.0, 1.12, 1.0]) + 0.02, 0, 1)
    out_root = Path(args.out)
    out_root.mkdir(parents=True, exist_ok=True)
    rows = []
    for cond in args.conditions.split(","):
        trouble = CONDITIONS[cond]
        calib = ring_cameras(8 if cond.endswith("8-views") else 4)
        colours = similar_rgb if trouble.similar else base_rgb
        r = CaptureRenderer(calib, colours, MARKER_RADIUS)
        parts, cpu, base_cpu, frames = [], 0.0, 0.0, 0
        t_render = time.time()
        for seed, (name, clip) in enumerate(clips.items()):
            d = out_root / cond / name
            d.mkdir(parents=True, exist_ok=True)
            scale = body_radii_scale(clip, MARKER_RADIUS)
            occ = occ_clip if trouble.occluder else None
            occ_scale = body_radii_scale(occ_clip, MARKER_RADIUS) if occ else None
            ext = ".avi" if trouble.codec == "mjpeg" else ".mp4"
            vids = [d / f"cam{v}{ext}" for v in range(len(calib))]
            truth = clip.markers_at(np.arange(int(np.floor(clip.duration * FPS)) + 1) / FPS)
            if args.rerender or not all(p.exists() for p in vids) or not (d / "labels.json"
                                                                            ).exists():
                render_take(r, calib, clip, trouble, d, occ, scale, occ_scale, colours, seed)
                labels = first_labels(r, calib, clip, colours, scale,
                                      np.random.default_rng(seed), occ, occ_scale)
                write_calibration(d / "cams.yaml", calib)
                write_labels(d / "labels.json", labels)
                np.save(d / "truth.npy", truth)
            labels = read_labels(d / "labels.json")
            take = open_take([str(p) for p in vids], calib)
            res, sec = track(take, calib, labels, **(BEFORE if args.no_checks else {}))
            write_take_c3d(d / f"{name}.c3d", res, calib)
            base_cpu += baseline_seconds(take)
            cpu += sec
            frames += res.n_frames
            parts.append(metrics(res, truth, labels.initial.frame))
            (d / "per_marker.json").write_text(json.dumps(parts[-1]["per_marker"], indent=1))
        t_render = time.time() - t_render
        s = summarise(parts)
        s.update({"condition": cond, "views": len(calib), "fps": frames / cpu,
                  "baseline_fps": frames / base_cpu, "wall_s": t_render})
        rows.append(s)
        r.release()
        print(f"{cond:15s} views {s['views']}  RMSE {s['rmse_mm']:5.2f} mm (p95 "
              f"{s['p95_mm']:5.1f})  predicted {s['pred_pct']:4.1f} % (RMSE "
              f"{s['rmse_pred_mm']:5.1f} mm)  lost {s['lost_pct']:4.2f} %  longest predicted "
              f"gap {s['longest_pred_s']:.2f} s  flagged {s['flagged_pct']:.2f} %  "
              f"{s['fps']:5.1f} fps vs baseline "
              f"{s['baseline_fps']:5.1f} fps ({s['fps'] / s['baseline_fps']:.2f}x)", flush=True)
    print()
    print("| condition | views | RMSE tracked (mm) | p95 (mm) | lost (%) | predicted (%) | "
          "RMSE predicted (mm) | longest predicted gap (s) | flagged (%) | fps (1 core) | "
          "baseline fps | ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for s in rows:
        print(f"| {s['condition']} | {s['views']} | {s['rmse_mm']:.2f} | {s['p95_mm']:.1f} | "
              f"{s['lost_pct']:.2f} | {s['pred_pct']:.1f} | {s['rmse_pred_mm']:.1f} | "
              f"{s['longest_pred_s']:.2f} | {s['flagged_pct']:.2f} | {s['fps']:.1f} | "
              f"{s['baseline_fps']:.1f} | "
              f"{s['fps'] / s['baseline_fps']:.2f} |")
    print(f"\n{sum(r['frames'] for r in rows[:1])} frames x 17 markers per condition "
          f"({', '.join(names)}); load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} "
          f"cores")
    (out_root / "results.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
