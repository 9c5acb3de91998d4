"""Dance motion features (thesis §3.2) and the rotation representation the models use.

* :func:`joint_displacements` — 3D joint displacements relative to the torso (§3.2.1): the
  whole-body rotation and translation, estimated from the torso points (hips and shoulders) as
  the rigid transform from the first frame, is removed, and each joint's displacement from its
  first-frame position remains.  (The thesis fits a 4x4 matrix to four torso points; a
  least-squares rigid fit (Kabsch) is the well-conditioned equivalent.)
* :func:`displacement_features` — ``[f, Δf, Δ²f]`` (eqs. 3.1–3.3).
* :func:`euler_features` — ``[Δf, Δ²f]`` of the Euler-angle pose frames (eqs. 3.4–3.6).
* :func:`to_model` / :func:`from_model` — the continuous representation for learning, see
  :func:`to_model` for why.

Differences follow the regression formula the thesis prints (with its sign typo fixed):
``Δf_n = (f_{n+1} - f_{n-1}) / 2``, edges repeated.
"""

from __future__ import annotations

import numpy as np

from livedance.motion.rotations import (
    euler_to_matrix,
    expmap_to_matrix,
    matrix_to_expmap,
)
from livedance.motion.skeleton import Skeleton

TORSO_JOINTS = ("LeftUpLeg", "RightUpLeg", "LeftArm", "RightArm")


def delta(f: np.ndarray) -> np.ndarray:
    """First difference along time (axis 0): ``(f[n+1] - f[n-1]) / 2``, edges repeated."""
    f = np.asarray(f, float)
    if len(f) < 2:
        return np.zeros_like(f)
    p = np.concatenate([f[:1], f, f[-1:]], axis=0)
    return 0.5 * (p[2:] - p[:-2])


def _kabsch(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotations ``R (n,3,3)`` and centroids with ``b ≈ R (a - ca) + cb``; a, b ``(n, k, 3)``."""
    ca, cb = a.mean(axis=1), b.mean(axis=1)
    h = np.einsum("nki,nkj->nij", a - ca[:, None], b - cb[:, None])
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("nij,njk->nik", u, vt)))
    fix = np.ones((len(a), 3))
    fix[:, 2] = d
    r = np.einsum("nji,nj,nkj->nik", vt, fix, u)  # V diag(1,1,d) U^T
    return r, ca, cb


def joint_displacements(pos: np.ndarray, names: list[str],
                        torso: tuple[str, ...] = TORSO_JOINTS) -> np.ndarray:
    """Torso-normalised joint displacements ``(n, J*3)`` from world positions ``(n, J, 3)``.

    Frame ``n``'s positions are mapped into the first frame by the rigid transform that best
    aligns the torso points, then the first frame's positions are subtracted.
    """
    pos = np.asarray(pos, float)
    idx = [names.index(t) for t in torso]
    ref = np.broadcast_to(pos[:1, idx], (len(pos), len(idx), 3))
    r, c_now, c_ref = _kabsch(pos[:, idx], ref)   # ref ≈ R (now - c_now) + c_ref
    back = np.einsum("nij,nkj->nki", r, pos - c_now[:, None]) + c_ref[:, None]
    return (back - pos[:1]).reshape(len(pos), -1)


def displacement_features(pos: np.ndarray, names: list[str]) -> np.ndarray:
    """``[f, Δf, Δ²f]`` per frame, ``(n, 9 J)`` (eq. 3.3)."""
    f = joint_displacements(pos, names)
    d = delta(f)
    return np.concatenate([f, d, delta(d)], axis=1)


def euler_features(angles: np.ndarray) -> np.ndarray:
    """``[Δf, Δ²f]`` of pose frames ``(n, n_dof)`` → ``(n, 2 n_dof)`` (eq. 3.6).

    The pose frames must be continuous in time (as :mod:`livedance.motion.mocap` makes them);
    the thesis drops the static angles for their 2*pi ambiguity and keeps only the differences.
    """
    d = delta(angles)
    return np.concatenate([d, delta(d)], axis=1)


def to_model(angles: np.ndarray, sk: Skeleton) -> np.ndarray:
    """Pose frames ``(n, n_dof)`` → the representation to model, ``(n, n_dof)``.

    Layout: root translation (3, m), the root's Euler angles (3: yaw first, unwrapped), then
    the exponential map (axis x angle, rad) of every other joint's local rotation (3 each).

    Why the exponential map for the joints: Euler angles have gimbal-lock singularities where a
    small change of pose makes two angles swing by large amounts — the raised arms of a dance
    hold sit near them — which distorts Gaussian statistics and the Δ/Δ² features; the
    exponential map is singular only at a rotation of pi, far outside the range of a joint
    relative to its parent, is locally Euclidean (its distance approximates the rotation angle),
    keeps three numbers per joint (so full-covariance Gaussians stay affordable, unlike the
    6-number continuous representation of Zhou et al.), and is continuous in time once the
    quaternion signs are aligned.  The root keeps its yaw-first Euler angles: the dancer turns
    through whole multiples of 2*pi, which an unwrapped yaw follows without bound, while pelvis
    pitch and roll stay small.
    """
    a = np.atleast_2d(np.asarray(angles, float))
    _, local = sk.split(a)
    out = np.empty_like(a)
    out[:, :6] = a[:, :6]
    for k, j in enumerate(sk.rot_joints[1:], start=1):
        out[:, 3 + 3 * k: 6 + 3 * k] = matrix_to_expmap(local[:, j], axis=0)
    return out


def from_model(x: np.ndarray, sk: Skeleton, ref: np.ndarray | None = None) -> np.ndarray:
    """Inverse of :func:`to_model`: model frames → continuous Euler pose frames.

    ``ref (n_dof,)``: the pose frame just before ``x`` (a stream converted chunk by chunk):
    the result then continues it without a branch flip or 2π jump.
    """
    from livedance.motion.mocap import angles_from_rotations

    x = np.atleast_2d(np.asarray(x, float))
    if ref is not None:
        ref = np.asarray(ref, float).reshape(1, -1)
        prev = to_model(ref, sk)
        out = from_model(np.concatenate([prev, x]), sk)
        e0, r0 = out[0, 6:].reshape(-1, 3), ref[0, 6:].reshape(-1, 3)
        e = out[1:, 6:].reshape(len(x), -1, 3)
        # per joint: the whole chunk on the reference's branch, then shifted by 2π multiples
        flip = np.abs(_wrap(e0 - r0)).sum(-1) > np.abs(_wrap(_other_branch(e0) - r0)).sum(-1)
        e = np.where(flip[None, :, None], _other_branch(e), e)
        e0 = np.where(flip[:, None], _other_branch(e0), e0)
        e += (2 * np.pi * np.round((r0 - e0) / (2 * np.pi)))[None]
        out = out[1:]
        out[:, 6:] = e.reshape(len(x), -1)
        return out
    n = len(x)
    local = np.broadcast_to(np.eye(3), (n, sk.n_joints, 3, 3)).copy()
    local[:, 0] = euler_to_matrix(x[:, 3:6], sk.orders[0])
    for k, j in enumerate(sk.rot_joints[1:], start=1):
        local[:, j] = expmap_to_matrix(x[:, 3 + 3 * k: 6 + 3 * k])
    out = angles_from_rotations(sk, x[:, :3], local)
    out[:, 3:6] = x[:, 3:6]  # keep the root's unbounded yaw exactly
    return out


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _other_branch(e: np.ndarray) -> np.ndarray:
    """The other Euler solution of the same rotation: ``(a + π, π − b, c + π)``."""
    o = e + np.array([np.pi, 0.0, np.pi])
    o[..., 1] = np.pi - e[..., 1]
    return o
