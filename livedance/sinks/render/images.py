"""Images of the renderer made on the CPU with OpenCV: caption text and PNG files."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from livedance.errors import LivedanceError, atomic_output, check_output_path

__all__ = ["text_image", "write_png"]


def text_image(text: str, px: int) -> np.ndarray:
    """RGBA ``(h, w, 4)`` uint8 image of ``text`` (lines split at ``\\n``; white on a
    translucent dark panel) in letters of about ``px`` pixels."""
    import cv2  # heavy (~0.1 s): imported only when a caption is drawn

    font = cv2.FONT_HERSHEY_DUPLEX
    sc = px / 22.0
    th = max(1, int(round(sc * 1.3)))
    lines = text.split("\n")
    sizes = [cv2.getTextSize(ln, font, sc, th + 2)[0] for ln in lines]
    lh = int(px * 1.45)
    W = max(sz[0] for sz in sizes) + 2 * int(px * 0.5)
    H = lh * len(lines) + int(px * 0.5)
    img = np.zeros((H, W, 4), dtype=np.uint8)
    img[..., 3] = 0
    pad = int(px * 0.5)
    # translucent panel
    img[:, :, :3] = 20
    img[:, :, 3] = 120
    for k, ln in enumerate(lines):
        org = (pad, pad // 2 + lh * k + px)
        cv2.putText(img, ln, org, font, sc, (255, 255, 255, 255), th, cv2.LINE_AA)
    return img


def write_png(path: str | os.PathLike, img: np.ndarray, force: bool = False) -> Path:
    """Write ``img`` ``(H, W, 3)`` uint8 RGB as a PNG, atomically; refuses to overwrite an
    existing file without ``force`` (:func:`~livedance.errors.check_output_path`)."""
    import cv2  # heavy (~0.1 s): imported only when a PNG is written

    p = check_output_path(path, force=force)
    with atomic_output(p) as tmp:
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(img[:, :, ::-1])):
            raise LivedanceError(f"{p}: could not write PNG")
    return p
