"""Pick each joint's Euler order on the ChoreoNet capture: the order whose middle angle stays
farthest from gimbal lock (smallest share of frames with |middle| > 75 degrees).

Usage: python bench/euler_orders.py [../shared/data/choreonet]
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

from livedance.data.c3d import read_c3d
from livedance.motion.mocap import fit_offsets, joint_centres, local_rotations, world_rotations
from livedance.motion.rotations import matrix_to_euler
from livedance.motion.skeleton import canonical_skeleton

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("../shared/data/choreonet")
    base = canonical_skeleton()
    counts = {j: np.zeros(len(ORDERS)) for j in base.rot_joints}
    total = 0
    warnings.simplefilter("ignore")
    for f in sorted((root / "raw_c3d").glob("*.c3d")):
        jc = joint_centres(read_c3d(f), base)
        sk = fit_offsets(base, jc, f.stem)
        local = local_rotations(sk, world_rotations(sk, jc.pos, jc.root_frame, jc.refs, True))
        total += len(local)
        for j in base.rot_joints:
            for k, o in enumerate(ORDERS):
                mid = matrix_to_euler(local[:, j], o)[:, 1]
                counts[j][k] += np.sum(np.abs(mid) > np.radians(75))
    print(f"{total} frames; share of frames with |middle angle| > 75 deg per order")
    print(f"{'joint':14s} " + " ".join(f"{o:>7s}" for o in ORDERS) + "   current  best")
    for j in base.rot_joints:
        share = counts[j] / total
        best = ORDERS[int(np.argmin(share))]
        print(f"{base.names[j]:14s} " + " ".join(f"{100 * x:6.2f}%" for x in share)
              + f"   {base.orders[j]:>7s}  {best}")


if __name__ == "__main__":
    main()
