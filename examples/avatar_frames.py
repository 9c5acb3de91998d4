"""Write the example frames ``examples/avatar-*.png`` of the synthetic test dancer.

    python examples/avatar_frames.py [--force]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from livedance.sinks import render as avatar  # noqa: E402
from livedance.sinks import testfigure as tf  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--force", action="store_true", help="overwrite existing frames")
    args = ap.parse_args(argv)
    fps = 60.0
    shots = [  # (time s, camera azimuth, elevation, caption)
        (1.05, 18.0, 9.0, "figure 1/4  basic step   beat 3"),
        (2.30, -35.0, 14.0, "figure 2/4  side sway   beat 1"),
        (3.40, 160.0, 22.0, "figure 3/4  turn   beat 2"),
    ]
    for k, (t, az, el, cap) in enumerate(shots, start=1):
        cam = avatar.Camera(azimuth=az, elevation=el)
        r = avatar.AvatarRenderer(tf.PARENTS, tf.NAMES, size=(1280, 720), camera=cam)
        # settle the follow camera on the motion leading up to the shot
        n = int(t * fps)
        for i in range(n):
            r.draw(tf.pose(i / fps), dt=1 / fps)
        r.render(tf.pose(t), caption=cap, dt=1 / fps)
        out = r.save_png(HERE / f"avatar-{k}.png", force=args.force)
        print(out)
        r.release()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
