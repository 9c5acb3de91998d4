"""Rotation helpers, vectorised over any leading shape.

Conventions: rotation matrices act on column vectors (``v_parent = R @ v_local``); an Euler
order ``"ZXY"`` means ``R = Rz(a) @ Rx(b) @ Ry(c)`` with angles in that order, which is the BVH
convention (channels listed in that order) and scipy's intrinsic upper-case convention.
Quaternions are ``(w, x, y, z)``.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
from scipy.spatial.transform import Rotation

_EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def check_order(order: str) -> str:
    o = order.upper()
    if o not in _EULER_ORDERS:
        raise ValueError(f"Euler order must be one of {', '.join(_EULER_ORDERS)}, got {order!r}")
    return o


def _axis_matrix(axis: str, t: np.ndarray) -> np.ndarray:
    """Elementary rotations about ``axis`` by angles ``t (...)`` → ``(..., 3, 3)``."""
    c, s = np.cos(t), np.sin(t)
    m = np.zeros(t.shape + (3, 3))
    i, j = {"X": (1, 2), "Y": (2, 0), "Z": (0, 1)}[axis]
    k = 3 - i - j
    m[..., k, k] = 1.0
    m[..., i, i] = c
    m[..., j, j] = c
    m[..., i, j] = -s
    m[..., j, i] = s
    return m


def euler_to_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """``angles (..., 3)`` rad in ``order`` → rotation matrices ``(..., 3, 3)`` (numpy:
    ``R = R_{o0}(a0) @ R_{o1}(a1) @ R_{o2}(a2)``, scipy's intrinsic upper-case convention)."""
    a = np.asarray(angles, float)
    o = check_order(order)
    return (_axis_matrix(o[0], a[..., 0]) @ _axis_matrix(o[1], a[..., 1])
            @ _axis_matrix(o[2], a[..., 2]))


@functools.lru_cache(maxsize=32)
def _euler_plan(orders: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The elementary matrices of ``orders``' joints, flattened ``(3 m · 9,)``, with their
    ones and zeros set (``template``), and the flat places of their ``c, c, −s, s`` entries
    (``places (4 · 3 m,)``, in that order, angle slot by angle slot)."""
    axes = [check_order(o)[r] for o in orders for r in range(3)]
    template = np.zeros((len(axes), 3, 3))
    cc1, cc2, ms, ps = [], [], [], []
    for q, ax in enumerate(axes):
        i, j = {"X": (1, 2), "Y": (2, 0), "Z": (0, 1)}[ax]
        k = 3 - i - j
        template[q, k, k] = 1.0
        base = 9 * q
        cc1.append(base + 3 * i + i)
        cc2.append(base + 3 * j + j)
        ms.append(base + 3 * i + j)
        ps.append(base + 3 * j + i)
    template = template.reshape(-1)
    places = np.array(cc1 + cc2 + ms + ps)
    template.flags.writeable = places.flags.writeable = False
    return template, places


def euler_matrices(angles: np.ndarray, orders) -> np.ndarray:
    """Rotation matrices of joints with different Euler orders, in one go.

    Parameters
    ----------
    angles : ndarray, shape (..., m, 3)
        Each joint's Euler angles, rad, in its order.
    orders : sequence of str, length m
        The joints' Euler orders.

    Returns
    -------
    ndarray, shape (..., m, 3, 3)
        Joint ``k``'s matrices are ``euler_to_matrix(angles[..., k, :], orders[k])``, to the
        bit (the same elementary matrices and the same products), made with one cosine, one
        sine and two batched products whatever the mix of orders (a live block's few frames
        cost the numpy calls, not the arithmetic).
    """
    a = np.asarray(angles, float)
    lead, m = a.shape[:-2], a.shape[-2]
    if len(orders) != m or a.shape[-1] != 3:
        raise ValueError(f"angles {a.shape} do not match {len(orders)} Euler orders")
    template, places = _euler_plan(tuple(orders))
    flat = a.reshape(-1, 3 * m)
    c, s = np.cos(flat), np.sin(flat)
    E = np.empty((len(flat), len(template)))
    E[:] = template
    E[:, places] = np.concatenate((c, c, -s, s), axis=1)
    E = E.reshape(*lead, m, 3, 3, 3)
    return E[..., 0, :, :] @ E[..., 1, :, :] @ E[..., 2, :, :]


def matrix_to_euler(m: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` → Euler angles ``(..., 3)`` rad, middle angle in
    ``[-pi/2, pi/2]``, outer ones in ``(-pi, pi]``."""
    m = np.asarray(m, float)
    shp = m.shape[:-2]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gimbal-lock warning: the solution is still valid
        e = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_euler(check_order(order))
    return e.reshape(*shp, 3)


def continuous_euler(m: np.ndarray, order: str, axis: int = 0) -> np.ndarray:
    """Euler angles of a sequence of rotations ``(n, ..., 3, 3)`` without jumps.

    Each frame has two Euler solutions, ``(a, b, c)`` and ``(a + pi, pi - b, c + pi)``; the one
    closer to the previous frame is kept, then every channel is unwrapped so that no 2*pi jump
    remains.  Vectorised: the branch choice is made by comparing both solutions to the previous
    frame's canonical one, which is exact away from gimbal lock.
    """
    e1 = matrix_to_euler(m, order)
    e1 = np.moveaxis(e1, axis, 0)
    if len(e1) < 2:
        return np.moveaxis(e1, 0, axis)
    e2 = e1 + np.array([np.pi, 0.0, np.pi])
    e2[..., 1] = np.pi - e1[..., 1]
    wrap = _wrap
    # Branch of frame t relative to frame t-1 (both in canonical form): 0 same, 1 other.
    d_same = np.abs(wrap(e1[1:] - e1[:-1])).sum(-1)
    d_flip = np.abs(wrap(e2[1:] - e1[:-1])).sum(-1)
    flip_step = d_flip < d_same
    branch = np.concatenate([np.zeros_like(flip_step[:1]),
                             np.cumsum(flip_step, axis=0) % 2 == 1], axis=0)
    e = np.where(branch[..., None], e2, e1)
    e = np.unwrap(e, axis=0)
    return np.moveaxis(e, 0, axis)


def _wrap(x: np.ndarray) -> np.ndarray:
    return (x + np.pi) % (2 * np.pi) - np.pi


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` → unit quaternions ``(..., 4)`` as ``(w, x, y, z)``."""
    m = np.asarray(m, float)
    shp = m.shape[:-2]
    q = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()  # x y z w
    return np.roll(q, 1, axis=-1).reshape(*shp, 4)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    shp = q.shape[:-1]
    return Rotation.from_quat(np.roll(q.reshape(-1, 4), -1, axis=-1)).as_matrix().reshape(
        *shp, 3, 3)


def continuous_quat(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip quaternion signs along ``axis`` so consecutive ones have a non-negative dot product."""
    q = np.moveaxis(np.asarray(q, float), axis, 0)
    if len(q) < 2:
        return np.moveaxis(q, 0, axis)
    s = np.sign(np.sum(q[1:] * q[:-1], axis=-1))
    s[s == 0] = 1.0
    s = np.concatenate([np.ones_like(s[:1]), np.cumprod(s, axis=0)], axis=0)
    return np.moveaxis(q * s[..., None], 0, axis)


def matrix_to_expmap(m: np.ndarray, axis: int | None = 0) -> np.ndarray:
    """Rotation matrices → exponential-map (axis * angle) vectors ``(..., 3)``.

    With ``axis`` (the time axis) the quaternion signs are made continuous first, so the vectors
    stay continuous through angle pi (the angle then runs on to 2*pi instead of flipping the
    axis); ``axis=None`` gives the principal vector (angle in ``[0, pi]``) per rotation.
    """
    q = matrix_to_quat(m)
    if axis is not None:
        # start from the principal branch (w >= 0) at the first frame
        q0 = np.take(q, [0], axis=axis)
        q = q * np.where(q0[..., :1] < 0, -1.0, 1.0)
        q = continuous_quat(q, axis=axis)
    else:
        q = q * np.where(q[..., :1] < 0, -1.0, 1.0)
    w = np.clip(q[..., 0], -1.0, 1.0)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    ang = 2.0 * np.arctan2(s, w)
    scale = np.where(s > 1e-12, ang / np.maximum(s, 1e-300), 2.0)
    return v * scale[..., None]


def expmap_to_matrix(r: np.ndarray) -> np.ndarray:
    """Exponential-map vectors ``(..., 3)`` → rotation matrices ``(..., 3, 3)``."""
    r = np.asarray(r, float)
    shp = r.shape[:-1]
    return Rotation.from_rotvec(r.reshape(-1, 3)).as_matrix().reshape(*shp, 3, 3)


def matrix_to_6d(m: np.ndarray) -> np.ndarray:
    """The continuous 6D representation (Zhou et al. 2019): first two columns, ``(..., 6)``."""
    m = np.asarray(m, float)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def sixd_to_matrix(x: np.ndarray) -> np.ndarray:
    """Inverse of :func:`matrix_to_6d` by Gram-Schmidt (any 6-vector maps to a rotation)."""
    x = np.asarray(x, float)
    a, b = x[..., :3], x[..., 3:]
    c1 = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b - np.sum(c1 * b, axis=-1, keepdims=True) * c1
    c2 = b / np.linalg.norm(b, axis=-1, keepdims=True)
    c3 = np.cross(c1, c2)
    return np.stack([c1, c2, c3], axis=-1)


def frame_from_axes(primary: np.ndarray, secondary: np.ndarray, pa: int = 1, sa: int = 0
                    ) -> np.ndarray:
    """Orthonormal frames ``(..., 3, 3)`` (columns = axes) whose axis ``pa`` is along
    ``primary`` and whose axis ``sa`` lies in the plane of ``primary`` and ``secondary``
    (Gram-Schmidt).  Right-handed."""
    p = primary / np.linalg.norm(primary, axis=-1, keepdims=True)
    s = secondary - np.sum(secondary * p, axis=-1, keepdims=True) * p
    s = s / np.linalg.norm(s, axis=-1, keepdims=True)
    t = 3 - pa - sa
    out = np.empty(p.shape + (3,))
    out[..., :, pa] = p
    out[..., :, sa] = s
    # right-handed: e_t = e_(t+1) x e_(t+2) cyclically
    if (pa - t) % 3 == 1:   # pa = t+1, sa = t+2
        out[..., :, t] = np.cross(p, s)
    else:
        out[..., :, t] = np.cross(s, p)
    return out
