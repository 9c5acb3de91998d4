"""The steps of a dance: when the weight moves from one foot onto the other.

A *step* here is a **weight transfer**: the moment the pelvis, seen from above, passes from
being nearer one foot to being nearer the other.  With ``d_L``, ``d_R`` the horizontal distances
(m) from the root joint to the centre of each foot (ankle and toe), the support signal is
``s = d_L − d_R`` (negative: the weight is over the left foot), lightly smoothed; a step onto
the left foot is a zero crossing of ``s`` from positive to negative that goes on to pass
``−hysteresis`` (and the other way round for the right foot), so sway within a few centimetres
of the middle is not a step.  Its time is the zero crossing, interpolated between frames.

On the ballroom capture this finds the dances' rhythm: a rumba box (R-1, 8 beats) gives six
transfers at beats 1.1, 2.3, 3.5, 5.2, 6.3, 7.6 — quick, quick, slow, twice.  Steps alternate
feet by construction.  Used to put derived figures' steps on the beats
(:mod:`livedance.learn.derive`) and to measure where a generated dance steps
(``bench/waltz.py``).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from livedance.motion.rotations import euler_to_matrix, expmap_to_matrix
from livedance.motion.synthesize import FRAMES_PER_BEAT

#: Smoothing (frames of the beat grid, 24 per beat) of the support signal on grid frames.
GRID_SMOOTH = 2.0
#: How far (m) past the middle the pelvis must move for a crossing to count as a step.
HYSTERESIS = 0.03


def foot_centres(pos: np.ndarray, skeleton) -> np.ndarray:
    """Horizontal centre (x, z) of each foot (mean of ankle and toe) → ``(T, 2, 2)`` m,
    ``[:, 0]`` the left foot, ``[:, 1]`` the right; ``pos (T, J, 3)`` world positions."""
    out = []
    for side in ("Left", "Right"):
        j = [skeleton.index(f"{side}Foot"), skeleton.index(f"{side}Toe")]
        out.append(np.asarray(pos)[:, j][:, :, [0, 2]].mean(axis=1))
    return np.stack(out, axis=1)


def support_signal(pos: np.ndarray, skeleton, smooth: float = GRID_SMOOTH) -> np.ndarray:
    """``d_L − d_R`` per frame ``(T,)`` m: horizontal root-to-foot distance of the left foot
    minus the right's (negative: the weight is over the left foot), Gaussian-smoothed over
    ``smooth`` frames (0: raw)."""
    pos = np.asarray(pos, dtype=float)
    feet = foot_centres(pos, skeleton)
    root = pos[:, 0, [0, 2]]
    d = np.linalg.norm(feet - root[:, None], axis=2)
    s = d[:, 0] - d[:, 1]
    return gaussian_filter1d(s, smooth, mode="nearest") if smooth > 0 and len(s) > 3 else s


def transfers_of_signal(s: np.ndarray, hysteresis: float = HYSTERESIS
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Weight transfers of a support signal ``s (T,)`` (m, see :func:`support_signal`).

    Returns ``(times, feet)``: ``times (k,)`` in frames (fractional: the zero crossing) and
    ``feet (k,)`` the foot that takes the weight, ``"L"`` or ``"R"``.  The support at the start
    is not a transfer unless the pelvis starts between the feet (``|s[0]| ≤ hysteresis``): then
    the weight moving onto the first foot is one (a take cut on a step starts with it).
    Consecutive transfers alternate feet.
    """
    s = np.asarray(s, dtype=float)
    times: list[float] = []
    feet: list[str] = []
    state = 0  # -1 weight on the left, +1 on the right, 0 not yet known
    between = len(s) > 0 and abs(s[0]) <= hysteresis
    for i in np.flatnonzero(np.abs(s) > hysteresis):
        side = -1 if s[i] < 0 else 1
        if side == state:
            continue
        if state != 0 or between:
            k = i
            while k > 0 and np.sign(s[k - 1]) == side:  # back to the zero crossing
                k -= 1
            if k == 0:
                t = 0.0
            else:
                a, b = s[k - 1], s[k]
                t = (k - 1) + (a / (a - b) if a != b else 1.0)
            times.append(float(t))
            feet.append("L" if side < 0 else "R")
        state = side
    return np.array(times, dtype=float), np.array(feet, dtype="<U1")


def weight_transfers(pos: np.ndarray, skeleton, smooth: float = GRID_SMOOTH,
                     hysteresis: float = HYSTERESIS) -> tuple[np.ndarray, np.ndarray]:
    """Weight transfers of world positions ``pos (T, J, 3)`` (m, Y up) of ``skeleton``:
    ``(times in frames, feet)``, see :func:`transfers_of_signal`."""
    return transfers_of_signal(support_signal(pos, skeleton, smooth), hysteresis)


def model_positions(frames: np.ndarray, skeleton) -> np.ndarray:
    """Joint world positions ``(n, J, 3)`` m of model frames ``(n, D)``
    (:func:`livedance.motion.features.to_model` layout: root translation, root Euler angles,
    exponential maps), by forward kinematics on the rotation matrices — without converting
    back to Euler angles, which costs ten times more."""
    x = np.atleast_2d(np.asarray(frames, dtype=float))
    n = len(x)
    local = np.broadcast_to(np.eye(3), (n, skeleton.n_joints, 3, 3)).copy()
    local[:, 0] = euler_to_matrix(x[:, 3:6], skeleton.orders[0])
    for k, j in enumerate(skeleton.rot_joints[1:], start=1):
        local[:, j] = expmap_to_matrix(x[:, 3 + 3 * k: 6 + 3 * k])
    return skeleton.fk_matrices(x[:, :3], local)


def grid_steps(frames: np.ndarray, skeleton) -> tuple[np.ndarray, np.ndarray]:
    """Weight transfers of beat-grid model frames ``(n, D)``
    (:func:`livedance.motion.synthesize.figure_frames`): ``(times in beats, feet)``."""
    t, f = weight_transfers(model_positions(frames, skeleton), skeleton, GRID_SMOOTH)
    return t / FRAMES_PER_BEAT, f


def step_timing(step_times: np.ndarray, beats: np.ndarray, near: float = 0.15) -> dict:
    """How steps at ``step_times`` (s) sit on the beats ``beats`` (s) of the span danced.

    Returns ``steps_per_beat`` (steps over the beat intervals of the span), ``offset_median``
    and ``offset_p90`` (distance of each step to its nearest beat, in beat periods: 0 = on the
    beat, 0.5 = half-way) and ``beats_with_step``, the share of the beats with a step within
    ``near`` of a beat period.
    """
    b = np.asarray(beats, dtype=float)
    t = np.asarray(step_times, dtype=float)
    t = t[(t >= b[0] - 0.5 * (b[1] - b[0])) & (t <= b[-1] + 0.5 * (b[-1] - b[-2]))] \
        if len(b) >= 2 else t[:0]
    if len(t) == 0:
        return {"steps_per_beat": 0.0, "offset_median": float("nan"),
                "offset_p90": float("nan"), "beats_with_step": 0.0}
    idx = np.interp(t, b, np.arange(len(b), dtype=float))
    off = np.abs(idx - np.round(idx))
    hit = np.unique(np.round(idx[off <= near]).astype(int))
    return {"steps_per_beat": float(len(t) / (len(b) - 1)),
            "offset_median": float(np.median(off)), "offset_p90": float(np.percentile(off, 90)),
            "beats_with_step": float(len(hit) / len(b))}
