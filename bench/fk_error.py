"""FK reconstruction error and angle continuity of the marker solver over the ChoreoNet capture.

For every ``raw_c3d/*.c3d``: joint centres from the markers, the solved subject skeleton and
angles, forward kinematics, and the RMS distance between FK joints and the marker-based joint
centres.  Continuity: frame-to-frame steps of the Euler channels and of the model
representation (exponential map).  Baseline in the same run: the direct (non-chained) solution,
where bone-length errors accumulate down the chains.

Usage: python bench/fk_error.py [../shared/data/choreonet]
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np

from livedance.data.c3d import read_c3d
from livedance.motion.features import to_model
from livedance.motion.mocap import (
    angles_from_rotations,
    fit_offsets,
    joint_centres,
    local_rotations,
    solve,
)
from livedance.motion.skeleton import canonical_skeleton


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("../shared/data/choreonet")
    warnings.simplefilter("ignore")
    se = se_direct = 0.0
    n_pts = n_frames = 0
    steps_e, steps_m = [], []
    per_joint = None
    t0 = time.perf_counter()
    for f in sorted((root / "raw_c3d").glob("*.c3d")):
        m = read_c3d(f)
        s = solve(m)
        jc = joint_centres(m, canonical_skeleton())
        sk = fit_offsets(canonical_skeleton(), jc, f.stem)
        direct = sk.fk(angles_from_rotations(sk, jc.pos[:, 0], local_rotations(sk, jc.world)))
        e2 = s.error ** 2
        se += e2.sum()
        se_direct += np.sum((direct - jc.pos) ** 2)
        per_joint = e2.sum(0) if per_joint is None else per_joint + e2.sum(0)
        n_pts += e2.size
        n_frames += len(e2)
        steps_e.append(np.abs(np.diff(s.angles[:, 3:], axis=0)).ravel())
        steps_m.append(np.abs(np.diff(to_model(s.angles, s.skeleton)[:, 3:], axis=0)).ravel())
        print(f"{f.name:18s} {len(e2):6d} frames  FK RMS {1000 * s.rms_error:5.1f} mm  "
              f"(direct {1000 * np.sqrt(np.mean((direct - jc.pos) ** 2) * 3):5.1f} mm)")
    dt = time.perf_counter() - t0
    se_e, se_m = np.concatenate(steps_e), np.concatenate(steps_m)
    rms = np.sqrt(se / n_pts)
    rms_direct = np.sqrt(se_direct / n_pts)
    print(f"\n{n_frames} frames ({n_frames / 80 / 60:.1f} min at 80 Hz), {dt:.1f} s")
    print(f"FK RMS error over the whole capture: {1000 * rms:.2f} mm "
          f"(direct baseline {1000 * rms_direct:.2f} mm, ratio {rms / rms_direct:.2f})")
    names = canonical_skeleton().names
    worst = np.argsort(-per_joint)[:5]
    print("worst joints: " + ", ".join(
        f"{names[j]} {1000 * np.sqrt(per_joint[j] / n_frames):.1f} mm" for j in worst))
    for lab, st in (("Euler", se_e), ("expmap", se_m)):
        print(f"{lab:6s} steps per frame: 99.9th pct {np.percentile(st, 99.9):.3f} rad, "
              f"> 0.5 rad: {np.mean(st > 0.5) * 100:.4f}% ({int(np.sum(st > 0.5))}), "
              f"> pi: {int(np.sum(st > np.pi))}")


if __name__ == "__main__":
    main()
