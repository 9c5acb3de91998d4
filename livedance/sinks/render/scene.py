"""Per-frame scene maths of the renderer: the camera's view-projection, the lights in the
camera's yaw frame, the key light's shadow view, and the feet's floor-contact cue."""

from __future__ import annotations

import math

import numpy as np

from livedance.sinks.render.glmath import look_at, orthographic, perspective

__all__ = ["FootContact", "key_light_view", "light_directions", "view_projection"]


def view_projection(eye: np.ndarray, target: np.ndarray, fov: float, aspect: float,
                    scale: float) -> np.ndarray:
    """Projection times view ``(4, 4)`` of a camera at ``eye`` ``(3,)`` looking at ``target``
    ``(3,)`` (m), vertical field of view ``fov`` (degrees), ``aspect`` width / height, clip
    planes set from the distance and the body ``scale``."""
    view = look_at(eye, target)
    dist = float(np.linalg.norm(eye - target))
    proj = perspective(fov, aspect, max(0.05 * scale, dist * 0.05), dist * 12 + 40 * scale)
    return proj @ view


def light_directions(azimuth: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit directions ``(3,)`` towards the key (front-right-above), fill (left) and rim
    (behind) lights, in the yaw frame of a camera at ``azimuth`` (degrees)."""
    az = math.radians(azimuth)
    yaw = np.array([[math.cos(az), 0, math.sin(az)], [0, 1, 0],
                    [-math.sin(az), 0, math.cos(az)]])

    def d(v):
        v = yaw @ np.asarray(v, dtype=np.float64)
        return v / np.linalg.norm(v)

    return d((0.55, 1.05, 0.75)), d((-0.9, 0.35, 0.45)), d((-0.2, 0.7, -1.0))


def key_light_view(target: np.ndarray, floor_y: float, key: np.ndarray,
                   scale: float) -> np.ndarray:
    """The shadow map's view-projection ``(4, 4)``: orthographic from the key light (direction
    ``key`` ``(3,)``) around the camera ``target`` ``(3,)`` above the floor at ``floor_y`` (m),
    for a body of ``scale``."""
    s = scale
    c = np.array([target[0], floor_y + 0.9 * s, target[2]])
    ext = 1.7 * s
    lview = look_at(c + key * 4 * s, c, up=(0, 0, -1) if abs(key[1]) > 0.99 else (0, 1, 0))
    return orthographic(ext, ext, 0.5 * s, 8.5 * s) @ lview


class FootContact:
    """The floor-contact cue of up to four feet: a foot is in contact when low and slow; the
    cue follows contact with a 60 ms time constant.

    Attributes
    ----------
    level : ndarray, shape (4,)
        Contact level of each foot in [0, 1].
    """

    def __init__(self):
        self.level = np.zeros(4)
        self._prev: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the feet's last positions and contact (start of a new clip)."""
        self.level[:] = 0.0
        self._prev = None

    def update(self, P: np.ndarray, feet: list[list[int]], floor_y: float, scale: float,
               dt: float) -> np.ndarray:
        """Advance by one pose.

        Parameters
        ----------
        P : ndarray, shape (J, 3), metres
            Joint positions.
        feet : list of lists of int
            The joints of each foot (at most four feet).
        floor_y : float
            Floor height (m).
        scale : float
            Body scale (1 = a 1.75 m person).
        dt : float
            Seconds since the previous pose.

        Returns
        -------
        ndarray, shape (4, 4)
            Per foot: floor position ``x``, ``z`` (m), decal radius (m, 0: none) and strength.
        """
        s = scale
        out = np.zeros((4, 4))
        if feet:
            fp = np.array([P[f].mean(0) for f in feet])
            low = np.array([P[f, 1].min() for f in feet]) - floor_y
            if self._prev is not None and self._prev.shape == fp.shape and dt > 0:
                speed = np.linalg.norm(fp - self._prev, axis=1) / dt
            else:
                speed = np.zeros(len(fp))
            self._prev = fp
            on = (low < 0.07 * s) & (speed < 0.6 * s)
            k = 1.0 - math.exp(-max(dt, 1e-3) / 0.06) if dt > 0 else 1.0
            cur = self.level[: len(fp)]
            cur += (on.astype(float) - cur) * k
            near = np.clip(1.0 - low / (0.35 * s), 0.0, 1.0)
            out[: len(fp), 0] = fp[:, 0]
            out[: len(fp), 1] = fp[:, 2]
            out[: len(fp), 2] = 0.11 * s * (0.6 + 0.4 * near) * (near > 0)
            out[: len(fp), 3] = cur * near
        return out
