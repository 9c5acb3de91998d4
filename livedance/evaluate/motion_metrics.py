"""Motion quality figures on joint world positions ``(T, J, 3)`` in metres, Y up.

* :func:`beat_alignment_score` — AIST++'s BAS: the kinematic beats are the local minima of the
  mean joint speed; each music beat scores ``exp(−d² / 2σ²)`` with ``d`` the distance to the
  nearest kinematic beat (σ = 3 frames at 60 fps, i.e. 50 ms); BAS is their mean.
* :func:`foot_skating_ratio` — the fraction of frames in which a foot that is on the floor
  (height below ``contact_height``) slides faster than ``slide_speed``.
* :func:`mean_jerk` — mean magnitude of the third time derivative of the joint positions (m/s³).
* :func:`boundary_velocity_ratio` — peak joint angular velocity within ±100 ms of the figure
  boundaries over the peak inside figures.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d


def kinetic_speed(pos: np.ndarray, fps: float, smooth: float = 1.0) -> np.ndarray:
    """Mean joint speed per frame ``(T,)`` in m/s (central differences, light smoothing)."""
    v = np.gradient(np.asarray(pos, dtype=float), axis=0) * fps
    s = np.linalg.norm(v, axis=2).mean(axis=1)
    return gaussian_filter1d(s, smooth) if smooth > 0 else s


def kinematic_beats(pos: np.ndarray, fps: float, smooth: float = 1.0) -> np.ndarray:
    """Times (s) of the local minima of the kinetic speed (the dance's own beats)."""
    s = kinetic_speed(pos, fps, smooth)
    i = np.flatnonzero((s[1:-1] < s[:-2]) & (s[1:-1] <= s[2:])) + 1
    return i / fps


def beat_alignment_score(pos: np.ndarray, fps: float, music_beats: np.ndarray,
                         sigma_s: float = 0.05) -> float:
    """AIST++ Beat Alignment Score in [0, 1] (music beats outside the motion are ignored)."""
    kb = kinematic_beats(pos, fps)
    mb = np.asarray(music_beats, dtype=float)
    mb = mb[(mb >= 0) & (mb <= (len(pos) - 1) / fps)]
    if len(mb) == 0 or len(kb) == 0:
        return 0.0
    j = np.clip(np.searchsorted(kb, mb), 1, len(kb) - 1) if len(kb) > 1 else np.zeros(len(mb),
                                                                                          int)
    d = np.minimum(np.abs(kb[j] - mb), np.abs(kb[np.maximum(j - 1, 0)] - mb))
    return float(np.mean(np.exp(-(d**2) / (2 * sigma_s**2))))


def foot_skating_ratio(pos: np.ndarray, fps: float, feet: list[int],
                       contact_height: float = 0.05, slide_speed: float = 0.25,
                       floor: float | None = None) -> float:
    """Fraction of (frame, foot) pairs in floor contact whose horizontal speed > ``slide_speed``.

    ``feet``: joint indices of the ankles/toes; ``floor``: floor height (default: the 2nd
    percentile of those joints' heights).  Contact is a height within ``contact_height`` m of
    the floor.  Returns 0 when no foot touches the floor.
    """
    p = np.asarray(pos, dtype=float)[:, feet]  # (T, F, 3)
    y = p[..., 1]
    floor = float(np.percentile(y, 2)) if floor is None else floor
    contact = (y - floor) < contact_height
    v = np.linalg.norm(np.gradient(p[..., [0, 2]], axis=0), axis=-1) * fps
    n = contact.sum()
    return float(((v > slide_speed) & contact).sum() / n) if n else 0.0


def mean_jerk(pos: np.ndarray, fps: float) -> float:
    """Mean over frames and joints of ``|d³x/dt³|`` (m/s³)."""
    p = np.asarray(pos, dtype=float)
    if len(p) < 4:
        return 0.0
    j = np.diff(p, n=3, axis=0) * fps**3
    return float(np.linalg.norm(j, axis=2).mean())


def angular_speed(angles: np.ndarray, fps: float) -> np.ndarray:
    """Peak-over-channels angular speed per frame ``(T,)`` (rad/s) of rotation channels."""
    a = np.asarray(angles, dtype=float)
    return np.abs(np.gradient(a, axis=0)).max(axis=1) * fps


def boundary_velocity_ratio(angles: np.ndarray, fps: float, boundaries_s: np.ndarray,
                            window_s: float = 0.1) -> float:
    """Peak angular speed within ±``window_s`` of a figure boundary / peak inside figures.

    ``angles (T, C)``: rotation channels only (rad); ``boundaries_s``: interior boundary times.
    The in-figure peak is the 99th percentile of the frames outside every window (robust to a
    single outlier frame).
    """
    w = angular_speed(angles, fps)
    t = np.arange(len(w)) / fps
    b = np.asarray(boundaries_s, dtype=float)
    if len(b) == 0:
        return 1.0
    near = (np.abs(t[:, None] - b[None, :]) <= window_s).any(axis=1)
    if near.all() or not near.any():
        return 1.0
    inside = np.percentile(w[~near], 99)
    at = np.array([w[np.abs(t - bb) <= window_s].max() for bb in b
                   if (np.abs(t - bb) <= window_s).any()])
    return float(np.mean(at) / max(inside, 1e-9))
