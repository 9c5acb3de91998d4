"""The dance as VMC protocol (Virtual Motion Capture) for VSeeFace, Warudo, VNyan, EVMC4U…

VMC is OSC over UDP (default port 39539) describing a Unity humanoid.  Every frame one bundle:

* ``/VMC/Ext/OK  i i i i`` — loaded 1, calibration state 3 (calibrated), calibration mode 0
  (normal), tracking status 1 (good);
* ``/VMC/Ext/T  f`` — the song time (s);
* ``/VMC/Ext/Root/Pos  s f f f f f f f`` — ``"root"``, the avatar root: the hips' floor
  projection and heading (position x y z, rotation quaternion x y z w);
* ``/VMC/Ext/Bone/Pos  s f f f f f f f`` — per bone (:data:`BONES`, Unity ``HumanBodyBones``
  names): its local position and **local rotation** relative to its Unity parent bone.

Coordinates: Unity is left-handed, Y up, the avatar faces +Z, its left is −X; livedance is
right-handed, Y up, facing +Z, left = +X.  The conversion is the mirror ``S = diag(−1, 1, 1)``:
positions ``(x, y, z) → (−x, y, z)``, rotations ``R → S R S``, i.e. quaternions
``(w, x, y, z) → (x, −y, −z, w)`` in VMC's x y z w order.

Rest pose: VMC receivers apply the rotations to a normalised humanoid (VRM) whose bones all
have identity rotation in its **T-pose** (arms straight out sideways, palms down, legs straight,
feet flat).  livedance's rest has the arms hanging, palms in.  Convention: each bone's VMC world
rotation is ``G_j = W_j C_j`` with ``W_j`` the livedance world rotation and ``C_j`` the fixed
rotation carrying the T-pose onto the livedance rest: identity for every bone except the arm
chain (upper arm, forearm, hand), where it is −90° (left) / +90° (right) about the forward (Z)
axis — the arm lowered sideways from horizontal, which turns palms-down into palms-in.  The
local rotation sent is ``G_parent⁻¹ G_j`` (mirrored); the local position is the bone's rest
offset in its parent's T-pose frame ``C_parent⁻¹ o_j`` (mirrored).  Recomposing the received
bones down the chain therefore gives exactly livedance's joint positions and bone directions
(mirrored), and livedance's own T-pose (upper arms raised 90°) is sent as identity rotations
(``tests/test_sinks_vmc.py`` checks both).  ``UpperChest`` and the fingers are not sent (they
keep the avatar's rest); livedance's end sites have no rotation, ``LeftToes``/``RightToes`` are
sent as identity.
"""

from __future__ import annotations

import numpy as np

from livedance.frames import Frame
from livedance.motion.skeleton import canonical_skeleton
from livedance.sinks.base import Sink, quat_from_matrix, udp_socket
from livedance.sinks.osc import BundleTemplate

#: livedance joint → Unity HumanBodyBones name.
BONES: dict[str, str] = {
    "Hips": "Hips",
    "LeftUpLeg": "LeftUpperLeg", "LeftLeg": "LeftLowerLeg", "LeftFoot": "LeftFoot",
    "LeftToe": "LeftToes",
    "RightUpLeg": "RightUpperLeg", "RightLeg": "RightLowerLeg", "RightFoot": "RightFoot",
    "RightToe": "RightToes",
    "Spine": "Spine", "Spine1": "Chest", "Neck": "Neck", "Head": "Head",
    "LeftShoulder": "LeftShoulder", "LeftArm": "LeftUpperArm", "LeftForeArm": "LeftLowerArm",
    "LeftHand": "LeftHand",
    "RightShoulder": "RightShoulder", "RightArm": "RightUpperArm",
    "RightForeArm": "RightLowerArm", "RightHand": "RightHand",
}

#: The livedance → Unity mirror.
MIRROR = np.diag([-1.0, 1.0, 1.0])


def _rz(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def tpose_corrections(names: list[str]) -> np.ndarray:
    """``(J, 3, 3)`` rotations ``C_j`` carrying the VMC T-pose onto the livedance rest."""
    C = np.broadcast_to(np.eye(3), (len(names), 3, 3)).copy()
    for j, nm in enumerate(names):
        if nm in ("LeftArm", "LeftForeArm", "LeftHand"):
            C[j] = _rz(-90.0)
        elif nm in ("RightArm", "RightForeArm", "RightHand"):
            C[j] = _rz(90.0)
    return C


def to_unity_quat(m: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` in livedance axes → Unity quaternions ``(..., 4)``
    ``(x, y, z, w)`` of ``S m S``."""
    q = quat_from_matrix(m)
    return np.stack([q[..., 1], -q[..., 2], -q[..., 3], q[..., 0]], axis=-1)


class VmcSink(Sink):
    """Send every frame as a VMC protocol bundle to ``host:port`` (conventions above).

    ``skeleton``: the skeleton the frames pose (its names must include those of :data:`BONES`);
    default canonical.  ``root_on_floor``: put the hips' floor position and heading in
    ``/VMC/Ext/Root/Pos`` (so receivers that only move the root still travel and turn) and the
    rest in the ``Hips`` bone; ``False`` sends an identity root and the whole hips transform.
    """

    name = "vmc"

    def __init__(self, host: str, port: int = 39539, skeleton=None, root_on_floor: bool = True):
        sk = skeleton if skeleton is not None else canonical_skeleton()
        missing = [n for n in BONES if n not in sk.names]
        if missing:
            raise ValueError(f"skeleton lacks joints {', '.join(missing)} for VMC")
        self.host, self.port, self.skeleton = host, port, sk
        self.root_on_floor = bool(root_on_floor)
        self.sock, self.addr = udp_socket(host, port, f"VMC {host}:{port}")
        self.joints = np.array([sk.index(n) for n in BONES], int)
        self.bone_names = [BONES[n] for n in BONES]
        idx = {int(j): b for b, j in enumerate(self.joints)}
        # Unity parent of each sent bone, as an index into the sent bones (-1: the root)
        self.parent = np.array([idx[int(sk.parents[j])] if sk.parents[j] >= 0 else -1
                                for j in self.joints], int)
        C = tpose_corrections(sk.names)
        self.C = C[self.joints]
        Cp = np.where(self.parent[:, None, None] >= 0, self.C[np.maximum(self.parent, 0)],
                      np.eye(3))
        local_pos = np.einsum("bji,bj->bi", Cp, sk.offsets[self.joints])
        self.local_pos = local_pos
        msgs = [("/VMC/Ext/OK", "iiii"), ("/VMC/Ext/T", "f"),
                ("/VMC/Ext/Root/Pos", "sfffffff", ["root"])]
        msgs += [("/VMC/Ext/Bone/Pos", "sfffffff", [b]) for b in self.bone_names]
        self.template = BundleTemplate(msgs)
        self._ints = np.array([1, 3, 0, 1])
        self.sent = self.errors = 0
        self.last_error: OSError | None = None

    def describe(self) -> str:
        return f"VMC {self.host}:{self.port}"

    def bones(self, frame: Frame) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Root position ``(3,)``, root rotation ``(3, 3)`` and the bones' local positions
        ``(B, 3)`` and rotations ``(B, 3, 3)``, all in livedance axes (before the mirror)."""
        W = frame.rotations[self.joints]
        G = W @ self.C
        p0 = np.asarray(frame.positions[self.joints[0]], dtype=float)
        if self.root_on_floor:
            f = W[0][:, 2]
            yaw = np.arctan2(f[0], f[2])
            c, s = np.cos(yaw), np.sin(yaw)
            R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
            rp = np.array([p0[0], 0.0, p0[2]])
        else:
            R, rp = np.eye(3), np.zeros(3)
        Gp = np.where(self.parent[:, None, None] >= 0, G[np.maximum(self.parent, 0)], R)
        local = np.einsum("bji,bjk->bik", Gp, G)
        lpos = self.local_pos.copy()
        lpos[0] = R.T @ (p0 - rp)
        return rp, R, lpos, local

    def pack(self, frame: Frame) -> bytes:
        rp, R, lpos, local = self.bones(frame)
        q = to_unity_quat(np.concatenate([R[None], local]))
        p = np.concatenate([rp[None], lpos]) @ MIRROR
        vals = np.concatenate([[frame.time_s], np.concatenate([p, q], axis=1).ravel()])
        return self.template.pack(vals, self._ints)

    def send(self, frame: Frame) -> None:
        try:
            self.sock.sendto(self.pack(frame), self.addr)
            self.sent += 1
        except OSError as exc:
            self.errors += 1
            self.last_error = exc

    def close(self) -> None:
        self.sock.close()
