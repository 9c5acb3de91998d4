"""The pose shown: a dance's pose anchored on the floor, or the rest pose, blended at changes.

When the dance shown changes (a new dance, the end of one, a style change), the output moves
from the pose shown at that moment into the new one over :attr:`PoseBlender.blend_s`.  Each
dance is anchored on the floor where the dancer was when it first showed: its root moved and
turned so that it starts there, facing the same way — no slide into a new dance.  Between
dances the dancer stands in the rest pose where it stopped.
"""

from __future__ import annotations

import numpy as np

from livedance.motion.skeleton import Skeleton
from livedance.motion.synthesize import FOOT_CLEARANCE, ROOT_XZ, YAW

__all__ = ["PoseBlender"]


class PoseBlender:
    """Blends the output pose between dances and the rest pose.

    Parameters
    ----------
    skeleton : Skeleton
    blend_s : float
        Seconds over which the pose moves into a new dance or the rest pose.
    """

    def __init__(self, skeleton: Skeleton, blend_s: float = 0.5):
        self.skeleton, self.blend_s = skeleton, float(blend_s)
        a = np.zeros(skeleton.n_dof)
        a[1] = skeleton.hip_height() + FOOT_CLEARANCE
        self.rest = a
        self.reset()

    def reset(self) -> None:
        # the dance shown (-1: none), since when, from which pose, and each dance's anchor
        self._id, self._t = -1, -np.inf
        self._src, self._src_lift = self.rest, 0.0
        self._pose, self._lift = self.rest, 0.0
        self._anchors: dict[int, tuple] = {}

    def rest_at(self, pose: np.ndarray | None) -> np.ndarray:
        """The rest pose where ``pose (n_dof,)`` stands on the floor (its root xz and
        heading)."""
        r = self.rest.copy()
        if pose is not None:
            r[ROOT_XZ] = pose[ROOT_XZ]
            r[YAW] = pose[YAW]
        return r

    def blend(self, t: np.ndarray, did: np.ndarray, dpose: np.ndarray, dlift: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """Output poses of frames at times ``t (n,)`` s showing dance ``did (n,)`` (-1: none)
        with the dances' poses ``dpose (n, n_dof)`` and root lifts ``dlift (n,)`` m: the
        dance's anchored pose, or the rest pose where the dancer stands, moved into over
        :attr:`blend_s` from the pose shown when the dance (or none) changed.  Returns
        ``(angles (n, n_dof), lift (n,))``."""
        n = len(t)
        if n and np.all(did == self._id) and t[0] - self._t >= self.blend_s:  # no change
            if did[0] < 0:
                out = np.repeat(self.rest_at(self._src)[None], n, axis=0), dlift * 0
            else:
                out = self.anchored(int(did[0]), dpose), dlift
            self._pose, self._lift = out[0][-1], float(out[1][-1])
            return out
        angles, lift = np.empty_like(dpose), np.empty(n)
        for i in range(n):  # only around a change
            k = int(did[i])
            if k != self._id:
                self._id, self._t = k, float(t[i])
                self._src, self._src_lift = self._pose, self._lift
                if k >= 0 and k not in self._anchors:
                    src, p = self._src, dpose[i]
                    dyaw = src[YAW] - p[YAW]
                    self._anchors[k] = (dyaw, p[ROOT_XZ].copy(), src[ROOT_XZ].copy(),
                                        np.cos(dyaw), np.sin(dyaw))
            if k >= 0:
                tgt, tl = self.anchored(k, dpose[i: i + 1])[0], dlift[i]
            else:
                tgt, tl = self.rest_at(self._src), 0.0
            w = min(1.0, (t[i] - self._t) / self.blend_s)
            angles[i] = self._src + w * (tgt - self._src) if w < 1.0 else tgt
            lift[i] = self._src_lift + w * (tl - self._src_lift)
            self._pose, self._lift = angles[i], float(lift[i])
        return angles, lift

    def forget_before(self, k: int) -> None:
        """Dances before number ``k`` will not show again: forget their floor anchors."""
        for j in [j for j in self._anchors if j < k and j != self._id]:
            del self._anchors[j]

    def anchored(self, k: int, pose: np.ndarray) -> np.ndarray:
        """Dance ``k``'s poses ``(n, n_dof)`` moved by its floor anchor."""
        dyaw, p0, q0, c, s = self._anchors[k]
        out = pose.copy()
        # rot_y(dyaw, xz - p0) + q0, its cosine and sine made once per anchor
        (ix, iz), (px, pz), (qx, qz) = ROOT_XZ, p0, q0
        x, z = pose[:, ix] - px, pose[:, iz] - pz
        out[:, ix] = qx + (c * x + s * z)
        out[:, iz] = qz + (-s * x + c * z)
        out[:, YAW] += dyaw
        return out
