"""Open the interactive mannequin window with the synthetic test dancer.

    python examples/avatar_window.py          # needs a display (or: xvfb-run -a python ...)

Mouse: left-drag orbit, right/middle-drag (or shift+left) pan, wheel zoom.  Keys: arrows orbit,
+/- zoom, W/A/S/D pan, F follow on/off, R reset view, C or F12 capture a PNG, Space pause,
Esc/Q quit.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from livedance.sinks import render as avatar  # noqa: E402
from livedance.sinks import testfigure as tf  # noqa: E402


def main() -> int:
    with avatar.AvatarWindow(tf.PARENTS, tf.NAMES, size=(1280, 720)) as win:
        win.run(lambda t: tf.pose(t), fps=60,
                captions=lambda i: f"test dancer   beat {i // 30 % 4 + 1}")
        for p in win.captured:
            print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
