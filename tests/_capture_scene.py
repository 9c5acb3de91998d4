"""Small synthetic multicamera marker scenes for the capture tests, drawn with OpenCV.

Cameras look at the origin from a ring (Z up world); markers are filled discs of their
projected radius, drawn far to near (so a nearer marker hides a farther one), on a grey
background with optional noise.  An occluder (a grey bar) can hide a marker in chosen views and
frames.
"""

from __future__ import annotations

import cv2
import numpy as np

from livedance.capture.calib import Calibration, Camera
from livedance.capture.labels import Labels, LabelSet

COLOURS = {  # BGR, saturated, far apart in (Cr, Cb)
    "red": (40, 40, 220), "green": (60, 200, 40), "blue": (220, 80, 30),
    "yellow": (30, 220, 230), "magenta": (200, 40, 210), "cyan": (220, 210, 40),
}


def look_at_camera(name, eye, target, size=(320, 240), f=260.0, dist=(0.0, 0.0, 0.0, 0.0, 0.0)):
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    K = np.array([[f, 0, size[0] / 2 - 0.5], [0, f, size[1] / 2 - 0.5], [0, 0, 1]])
    return Camera(name, size, K, np.array(dist, float), R, -R @ eye)


def ring_rig(n=3, radius=3.0, height=1.6, size=(320, 240), f=260.0, dist=None) -> Calibration:
    cams = []
    for i in range(n):
        a = 2 * np.pi * i / n + 0.3
        eye = (radius * np.cos(a), radius * np.sin(a), height)
        d = dist if dist is not None else (-0.08 if i % 2 else 0.05, 0.01, 0.0, 0.0, 0.0)
        cams.append(look_at_camera(f"cam{i}", eye, (0, 0, 1.0), size, f, d))
    return Calibration(cams, "+z")


def trajectories(n_frames=60, n_markers=3, fps=30.0, seed=0) -> np.ndarray:
    """Smooth marker paths ``(T, M, 3)`` m around (0, 0, 1): circles and figure-eights."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / fps
    out = np.zeros((n_frames, n_markers, 3))
    for m in range(n_markers):
        c = np.array([0.35 * np.cos(2 * np.pi * m / n_markers),
                      0.35 * np.sin(2 * np.pi * m / n_markers), 1.0 + 0.2 * (m - 1)])
        w = 2 * np.pi * rng.uniform(0.3, 0.6)
        ph = rng.uniform(0, 2 * np.pi)
        out[:, m] = c + 0.15 * np.stack([np.cos(w * t + ph), np.sin(2 * w * t + ph),
                                         0.5 * np.sin(w * t)], 1)
    return out


def render(calib: Calibration, X: np.ndarray, colours: list[tuple], radius=0.03, noise=0.0,
           hide: dict | None = None, rng=None, background=(110, 110, 110)) -> list[np.ndarray]:
    """The N views of one frame: markers ``X`` (M, 3) as discs of ``colours`` (BGR);
    ``hide`` = {marker index: set of view indices} covered by a grey occluder."""
    imgs = []
    for v, cam in enumerate(calib):
        w, h = cam.image_size
        img = np.empty((h, w, 3), np.uint8)
        img[:] = background
        z = cam.to_camera(X)[:, 2]
        uv = cam.project(X)
        for m in np.argsort(-z):
            if not np.all(np.isfinite(uv[m])):
                continue
            r = cam.focal * radius / z[m]
            sh = 4
            c = (int(round(uv[m, 0] * 16)), int(round(uv[m, 1] * 16)))
            cv2.circle(img, c, int(round(r * 16)), colours[m], -1, cv2.LINE_AA, sh)
            if hide and v in hide.get(int(m), ()):
                cv2.circle(img, c, int(round((r + 3) * 16)), background, -1, cv2.LINE_AA, sh)
        if noise:
            rng = rng or np.random.default_rng(0)
            n = (rng.standard_normal(img.shape, np.float32) * noise).astype(np.int16)
            img = np.clip(img.astype(np.int16) + n, 0, 255).astype(np.uint8)
        imgs.append(img)
    return imgs


def labels_for(calib: Calibration, X0: np.ndarray, names: list[str], frame: int = 0):
    pix = {n: np.stack([cam.project(X0[m][None])[0] for cam in calib])
           for m, n in enumerate(names)}
    return Labels(list(names), [LabelSet(frame, pix)], None, len(calib))


def board_texture(cols: int, rows: int, px: int = 24, margin: int = 24) -> np.ndarray:
    """A checkerboard of ``(cols + 1) x (rows + 1)`` squares of ``px`` pixels with a white
    margin (grey uint8 image); its first inner corner, the one OpenCV's detector numbers 0, is
    between pixels margin + px - 1 and margin + px (pixel-centre coordinate margin + px - 0.5).
    """
    h, w = (rows + 1) * px + 2 * margin, (cols + 1) * px + 2 * margin
    img = np.full((h, w), 255, np.uint8)
    for r in range(rows + 1):
        for c in range(cols + 1):
            if (r + c) % 2 == 1:
                y, x = margin + r * px, margin + c * px
                img[y:y + px, x:x + px] = 0
    return img


def board_view(cam: Camera, R_wb: np.ndarray, t_wb: np.ndarray, cols: int, rows: int,
               square: float, px: int = 24, margin: int = 24) -> np.ndarray | None:
    """The board (pose ``X_world = R_wb X_board + t_wb``) seen by ``cam`` as a BGR image, white
    background replaced by mid grey; ``None`` when the board faces away from the camera."""
    tex = board_texture(cols, rows, px, margin)
    normal_to_cam = cam.centre - t_wb
    if np.dot(R_wb[:, 2], normal_to_cam) > 0:      # board Z points into the board
        return None
    s = square / px
    # texture pixel (u, v) -> board metres (X, Y, 0)
    o = margin + px - 0.5
    A = np.array([[s, 0, -o * s], [0, s, -o * s], [0, 0, 1]])
    R = cam.R @ R_wb
    t = cam.R @ t_wb + cam.t
    H = cam.K @ np.column_stack([R[:, 0], R[:, 1], t]) @ A
    w, h = cam.image_size
    img = cv2.warpPerspective(tex, H, (w, h), flags=cv2.INTER_AREA, borderValue=128)
    mask = cv2.warpPerspective(np.ones_like(tex), H, (w, h), flags=cv2.INTER_NEAREST)
    img = np.where(mask > 0, img, 128).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def rotation(axis, angle: float) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(axis, float) * angle)[0]
