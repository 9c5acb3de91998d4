"""Review drawing of the tracking (thesis Fig. 3.3): on each view, every marker's search window
(red; orange while the marker is carried by the prediction, grey when lost), its candidate
pixels (red), the reprojection of its 3D position (green dot) and of the prediction that placed
the window (yellow cross), with the marker names; views tiled into one video frame.
"""

from __future__ import annotations

import cv2
import numpy as np

from livedance.capture.calib import Calibration
from livedance.capture.tracker import LOST, PREDICTED, FrameResult, reproject

RED, ORANGE, GREY, GREEN, YELLOW, WHITE = ((40, 40, 255), (0, 160, 255), (150, 150, 150),
                                           (60, 255, 60), (0, 255, 255), (255, 255, 255))


def draw_view(img: np.ndarray, fr: FrameResult, view: int, calibration: Calibration,
              names: list[str], label: str = "") -> np.ndarray:
    """One view's BGR image with the tracking state of frame ``fr`` drawn on it (a copy)."""
    out = img.copy()
    cur = reproject(calibration, fr.xyz)[:, view]
    pred = reproject(calibration, fr.predicted)[:, view]
    for i, name in enumerate(names):
        x0, y0, x1, y1 = (int(v) for v in fr.windows[i, view])
        col = GREY if fr.state[i] == LOST else ORANGE if fr.state[i] == PREDICTED else RED
        if x1 > x0 and y1 > y0:
            if fr.masks is not None and fr.masks[i][view] is not None:
                m = fr.masks[i][view].astype(bool)
                roi = out[y0:y1, x0:x1]
                roi[m] = RED
            cv2.rectangle(out, (x0, y0), (x1 - 1, y1 - 1), col, 1)
        if np.all(np.isfinite(pred[i])):
            p = tuple(int(round(c)) for c in pred[i])
            cv2.drawMarker(out, p, YELLOW, cv2.MARKER_CROSS, 7, 1)
        if np.all(np.isfinite(cur[i])):
            p = tuple(int(round(c)) for c in cur[i])
            cv2.circle(out, p, 2, GREEN, -1, cv2.LINE_AA)
            cv2.putText(out, name, (p[0] + 5, p[1] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.33,
                        WHITE, 1, cv2.LINE_AA)
    text = f"{calibration[view].name}  frame {fr.frame}" + (f"  {label}" if label else "")
    cv2.putText(out, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, WHITE, 1, cv2.LINE_AA)
    return out


def tile(images: list[np.ndarray], max_width: int = 1280) -> np.ndarray:
    """Tile BGR images into a grid (2 columns for 2-4 views, 3 for more), scaled to at most
    ``max_width`` wide, with even width and height (for H.264)."""
    n = len(images)
    cols = 1 if n == 1 else 2 if n <= 4 else 3
    rows = (n + cols - 1) // cols
    h, w = images[0].shape[:2]
    s = min(1.0, max_width / (cols * w))
    tw, th = int(w * s) // 2 * 2, int(h * s) // 2 * 2
    grid = np.zeros((rows * th, cols * tw, 3), np.uint8)
    for k, img in enumerate(images):
        r, c = divmod(k, cols)
        im = img if (img.shape[1], img.shape[0]) == (tw, th) else cv2.resize(
            img, (tw, th), interpolation=cv2.INTER_AREA)
        grid[r * th:(r + 1) * th, c * tw:(c + 1) * tw] = im
    return grid


def review_frame(images: list[np.ndarray], fr: FrameResult, calibration: Calibration,
                 names: list[str], views: list[int] | None = None, max_width: int = 1280
                 ) -> np.ndarray:
    """The review picture of one frame: the chosen ``views`` (default all) drawn and tiled
    (BGR, for :func:`livedance.capture.video.write_bgr_video`)."""
    views = list(range(len(images))) if views is None else views
    drawn = [draw_view(images[v], fr, v, calibration, names) for v in views]
    return tile(drawn, max_width)
