"""GL maths of the renderer: the unit capsule mesh, projection and view matrices, and the
orbit camera that follows the dancer."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Camera", "capsule_mesh", "gl_bytes", "look_at", "orthographic", "perspective"]


def capsule_mesh(segments: int, rings: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit sphere split at the equator: vertices ``(n, 4)`` = (x, y, z, end), indices ``(m,)``.

    The lower hemisphere (end 0) and the upper (end 1) each have ``rings`` latitude bands; the
    equator ring is duplicated, one copy per end, and the band between them is the cylinder.
    Triangles wind counter-clockwise seen from outside.
    """
    lat_lo = np.linspace(-np.pi / 2, 0.0, rings + 1)
    lat_hi = np.linspace(0.0, np.pi / 2, rings + 1)
    lats = np.concatenate([lat_lo, lat_hi])
    ends = np.concatenate([np.zeros(rings + 1), np.ones(rings + 1)])
    lon = np.linspace(0.0, 2 * np.pi, segments + 1)
    LA, LO = np.meshgrid(lats, lon, indexing="ij")
    E = np.repeat(ends[:, None], segments + 1, axis=1)
    x = np.cos(LA) * np.cos(LO)
    z = -np.cos(LA) * np.sin(LO)
    y = np.sin(LA)
    verts = np.stack([x, y, z, E], axis=-1).reshape(-1, 4).astype(np.float32)
    nr, ns = len(lats), segments + 1
    i, k = np.meshgrid(np.arange(nr - 1), np.arange(segments), indexing="ij")
    v00 = i * ns + k
    v01 = i * ns + k + 1
    v10 = (i + 1) * ns + k
    v11 = (i + 1) * ns + k + 1
    tris = np.stack([np.stack([v00, v01, v11], -1), np.stack([v00, v11, v10], -1)], axis=2)
    # drop the degenerate triangles at the poles
    tris = tris.reshape(nr - 1, segments, 2, 3)
    keep = np.ones((nr - 1, segments, 2), dtype=bool)
    keep[0, :, 1] = True
    keep[0, :, 0] = False   # v00, v01 on the south pole coincide
    keep[-1, :, 1] = False  # v11, v10 on the north pole coincide
    idx = tris[keep].reshape(-1).astype(np.int32)
    return verts, idx


def perspective(fovy_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """OpenGL perspective projection ``(4, 4)``: vertical field of view ``fovy_deg``
    (degrees), ``aspect`` width / height, clip planes ``near``, ``far`` (m)."""
    f = 1.0 / math.tan(math.radians(fovy_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic(half_w: float, half_h: float, near: float, far: float) -> np.ndarray:
    """OpenGL orthographic projection ``(4, 4)`` of the box ``±half_w`` × ``±half_h`` (m)
    between ``near`` and ``far``."""
    m = np.eye(4)
    m[0, 0] = 1.0 / half_w
    m[1, 1] = 1.0 / half_h
    m[2, 2] = -2.0 / (far - near)
    m[2, 3] = -(far + near) / (far - near)
    return m


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """View matrix ``(4, 4)`` of a camera at ``eye`` ``(3,)`` looking at ``target`` ``(3,)``
    (m) with ``up`` ``(3,)`` up."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    if np.linalg.norm(s) < 1e-9:
        s = np.cross(f, [0.0, 0.0, 1.0])
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def gl_bytes(m: np.ndarray) -> bytes:
    """A ``(4, 4)`` matrix as the column-major float32 bytes OpenGL expects."""
    return np.ascontiguousarray(m.T, dtype=np.float32).tobytes()


@dataclass
class Camera:
    """Orbit camera around a target that follows the dancer.

    ``azimuth`` (deg, 0 = looking along −Z from +Z, i.e. at the front of a dancer facing +Z;
    with ``relative_to_facing`` it is counted from the dancer's facing direction at the first
    frame of a clip, so the camera starts in front of the dancer whatever the skeleton's axes),
    ``elevation`` (deg above the horizon), ``distance`` (in body scales: 1 ≈ 1.75 m body),
    ``pan`` (m, added to the target in the camera's right/up axes), ``fov`` (vertical, deg).
    ``follow_tau`` (s) is the time constant of the exponential smoothing of the target.
    """

    azimuth: float = 18.0
    elevation: float = 9.0
    distance: float = 2.1
    fov: float = 36.0
    pan: np.ndarray = field(default_factory=lambda: np.zeros(2))
    follow: bool = True
    follow_tau: float = 0.6
    deadzone: float = 0.25
    relative_to_facing: bool = True   # azimuth counted from the dancer's facing at clip start
    target: np.ndarray | None = None
    goal: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the smoothed target (the next :meth:`update` jumps to its goal)."""
        self.target = None
        self.goal = None

    def update(self, desired: np.ndarray, dt: float, scale: float = 1.0) -> np.ndarray:
        """Move the smoothed target towards ``desired`` over ``dt`` seconds; returns it.

        The camera re-aims only once the dancer is more than ``deadzone`` body scales from
        where it aims (horizontally), then glides there (time constant ``follow_tau``) and
        stops: dancing on the spot leaves the camera still.
        """
        desired = np.asarray(desired, dtype=np.float64)
        if self.target is None:
            self.target = desired.copy()
            self.goal = desired.copy()
        elif self.follow:
            off = desired - self.goal
            if math.hypot(off[0], off[2]) > self.deadzone * scale or abs(off[1]) > 0.5 * scale:
                self.goal = desired.copy()
            k = 1.0 - math.exp(-max(dt, 0.0) / max(self.follow_tau, 1e-6))
            step = (self.goal - self.target) * k
            if np.abs(self.goal - self.target).max() < 1e-4 * scale:
                self.target = self.goal.copy()
            else:
                self.target = self.target + step
        return self.target

    def eye_and_target(self, scale: float) -> tuple[np.ndarray, np.ndarray]:
        """Eye and target positions ``(3,)`` (m) for a body of ``scale``."""
        tgt = np.zeros(3) if self.target is None else self.target.copy()
        az, el = math.radians(self.azimuth), math.radians(self.elevation)
        back = np.array([math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])
        right = np.array([math.cos(az), 0.0, -math.sin(az)])
        up = np.cross(back, right)
        tgt = tgt + right * self.pan[0] + up * self.pan[1]
        d = self.distance * scale * 1.75
        return tgt + back * d, tgt
