"""A small synthetic dancer for exercising the renderer and the video writer.

A 22-joint skeleton (names in the ``l_knee`` style, Y up, facing +Z, metres, 1.75 m tall) and a
procedural forward-kinematics motion: hip sway, knee bounce, arm swings and a slow turn.  It is a
test fixture for the display path (no model behind it), used by the tests, ``bench/render.py``
and the example frames.
"""

from __future__ import annotations

import numpy as np

#: Joint names of the test skeleton.
NAMES = [
    "hips", "spine", "chest", "neck", "head", "head_end",
    "l_shoulder", "l_elbow", "l_wrist", "l_hand",
    "r_shoulder", "r_elbow", "r_wrist", "r_hand",
    "l_hip", "l_knee", "l_ankle", "l_toe",
    "r_hip", "r_knee", "r_ankle", "r_toe",
]
#: Parent of every joint (−1 for the root).
PARENTS = np.array([-1, 0, 1, 2, 3, 4, 2, 6, 7, 8, 2, 10, 11, 12, 0, 14, 15, 16, 0, 18, 19, 20])

# rest offsets from the parent (m); the dancer's left is +X
_OFFSETS = np.array([
    [0.0, 0.96, 0.0], [0.0, 0.12, 0.0], [0.0, 0.20, 0.0], [0.0, 0.20, 0.0], [0.0, 0.10, 0.0],
    [0.0, 0.19, 0.0],
    [0.18, 0.14, -0.01], [0.0, -0.28, 0.0], [0.0, -0.25, 0.0], [0.0, -0.08, 0.0],
    [-0.18, 0.14, -0.01], [0.0, -0.28, 0.0], [0.0, -0.25, 0.0], [0.0, -0.08, 0.0],
    [0.095, -0.05, 0.0], [0.0, -0.42, 0.0], [0.0, -0.42, 0.0], [0.0, -0.05, 0.14],
    [-0.095, -0.05, 0.0], [0.0, -0.42, 0.0], [0.0, -0.42, 0.0], [0.0, -0.05, 0.14],
])


def _rot(axis: str, a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def fk(local_rot: np.ndarray, root_pos: np.ndarray) -> np.ndarray:
    """World positions ``(22, 3)`` from local rotations ``(22, 3, 3)`` and the root position."""
    J = len(PARENTS)
    R = np.empty((J, 3, 3))
    P = np.empty((J, 3))
    for j in range(J):
        p = PARENTS[j]
        if p < 0:
            R[j] = local_rot[j]
            P[j] = root_pos
        else:
            R[j] = R[p] @ local_rot[j]
            P[j] = P[p] + R[p] @ _OFFSETS[j]
    return P


def pose(t: float, bpm: float = 120.0, turn: float = 0.25) -> np.ndarray:
    """Joint positions ``(22, 3)`` (m) of the test dance at time ``t`` (s).

    ``turn``: turns per 8 beats of the whole body about the vertical axis.
    """
    w = 2 * np.pi * bpm / 60.0 / 2.0          # one cycle per two beats
    ph = w * t
    L = np.tile(np.eye(3), (len(PARENTS), 1, 1))
    yaw = 2 * np.pi * turn * (bpm / 60.0 * t) / 8.0
    L[0] = _rot("y", yaw) @ _rot("z", 0.06 * np.sin(ph))
    L[1] = _rot("z", -0.05 * np.sin(ph)) @ _rot("x", 0.05)
    L[2] = _rot("y", 0.25 * np.sin(ph)) @ _rot("z", -0.04 * np.sin(ph))
    L[4] = _rot("x", -0.12 * np.sin(2 * ph))
    # arms: swing forward / out, elbows bend
    L[6] = _rot("z", 0.35 + 0.55 * (1 + np.sin(ph))) @ _rot("x", -0.6 * np.sin(ph))
    L[7] = _rot("x", -0.9 - 0.5 * np.sin(ph + 1.0))
    L[8] = _rot("x", -0.2)
    L[10] = _rot("z", -0.35 - 0.55 * (1 - np.sin(ph))) @ _rot("x", 0.6 * np.sin(ph))
    L[11] = _rot("x", -0.9 + 0.5 * np.sin(ph + 1.0))
    L[12] = _rot("x", -0.2)
    # legs: alternating steps with knee bends
    sl, sr = np.sin(ph), np.sin(ph + np.pi)
    L[14] = _rot("x", -0.35 * max(sl, 0.0) + 0.10 * min(sl, 0.0)) @ _rot("z", 0.05)
    L[15] = _rot("x", 0.7 * max(sl, 0.0) + 0.08)
    L[16] = _rot("x", -0.35 * max(sl, 0.0))
    L[18] = _rot("x", -0.35 * max(sr, 0.0) + 0.10 * min(sr, 0.0)) @ _rot("z", -0.05)
    L[19] = _rot("x", 0.7 * max(sr, 0.0) + 0.08)
    L[20] = _rot("x", -0.35 * max(sr, 0.0))
    bounce = -0.03 * (1 - np.cos(2 * ph)) / 2
    root = np.array([0.25 * np.sin(ph / 4), 0.96 + bounce - 0.02, 0.15 * np.sin(ph / 8)])
    P = fk(L, root)
    P[:, 1] -= min(P[16, 1], P[20, 1], P[17, 1], P[21, 1]) - 0.06  # ankles ~6 cm over the floor
    return P


def poses(n: int, fps: float = 60.0, t0: float = 0.0, **kw) -> np.ndarray:
    """``(n, 22, 3)`` poses at ``fps`` from ``t0`` seconds."""
    return np.stack([pose(t0 + i / fps, **kw) for i in range(n)])
