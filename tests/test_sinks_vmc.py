"""VMC protocol: message layout over real UDP, unit quaternions, and the rest-pose convention
verified by recomposing the received local bones along Unity's humanoid chain."""

from __future__ import annotations

import numpy as np
import pytest
from _udp import Receiver, decode
from scipy.spatial.transform import Rotation
from test_sinks import _motion

from livedance.frames import MotionSource
from livedance.motion.skeleton import canonical_skeleton
from livedance.motion.synthesize import Motion

#: Unity's HumanBodyBones hierarchy (body part, without fingers/eyes/jaw), no UpperChest.
UNITY_PARENT = {
    "Hips": None, "Spine": "Hips", "Chest": "Spine", "Neck": "Chest", "Head": "Neck",
    **{f"{s}{b}": p for s in ("Left", "Right") for b, p in (
        ("UpperLeg", "Hips"), ("LowerLeg", f"{s}UpperLeg"), ("Foot", f"{s}LowerLeg"),
        ("Toes", f"{s}Foot"), ("Shoulder", "Chest"), ("UpperArm", f"{s}Shoulder"),
        ("LowerArm", f"{s}UpperArm"), ("Hand", f"{s}LowerArm"))},
}
#: Unity bone → livedance joint it stands for, and the joint its bone points to.
JOINT = {"Hips": "Hips", "Spine": "Spine", "Chest": "Spine1", "Neck": "Neck", "Head": "Head",
         **{f"{s}{b}": f"{s}{j}" for s in ("Left", "Right") for b, j in (
             ("UpperLeg", "UpLeg"), ("LowerLeg", "Leg"), ("Foot", "Foot"), ("Toes", "Toe"),
             ("Shoulder", "Shoulder"), ("UpperArm", "Arm"), ("LowerArm", "ForeArm"),
             ("Hand", "Hand"))}}
S = np.diag([-1.0, 1.0, 1.0])


def _receive(src, **kw):
    from livedance.sinks.vmc import VmcSink

    with Receiver() as rx:
        with VmcSink("127.0.0.1", rx.port, skeleton=src.skeleton, **kw) as vmc:
            for i in range(src.n_frames):
                vmc.send(src.frame(i))
        got = rx.stop()
    return [decode(d) for _, d in got]


def _compose(bundle):
    """Unity world positions and rotations of the bones of one received bundle."""
    root = next(p for a, p in bundle if a == "/VMC/Ext/Root/Pos")
    assert root[0] == "root"
    bones = {p[0]: np.array(p[1:], float) for a, p in bundle if a == "/VMC/Ext/Bone/Pos"}
    pos = {None: np.array(root[1:4])}
    rot = {None: Rotation.from_quat(root[4:8]).as_matrix()}  # x y z w, Unity's order
    for b in UNITY_PARENT:  # parents listed before children
        if b not in bones:
            continue
        p = UNITY_PARENT[b]
        pos[b] = pos[p] + rot[p] @ bones[b][:3]
        rot[b] = rot[p] @ Rotation.from_quat(bones[b][3:]).as_matrix()
    return pos, rot, bones


def test_vmc_bundle_layout_names_and_unit_quaternions():
    src, m, sk = _motion(n=20)
    msgs = _receive(src)
    assert len(msgs) == 20
    for i, bundle in enumerate(msgs):
        addrs = [a for a, _ in bundle]
        assert addrs[:3] == ["/VMC/Ext/OK", "/VMC/Ext/T", "/VMC/Ext/Root/Pos"]
        assert dict(bundle)["/VMC/Ext/OK"] == [1, 3, 0, 1]
        assert dict(bundle)["/VMC/Ext/T"][0] == pytest.approx(src.frame(i).time_s, abs=1e-5)
        bones = [p for a, p in bundle if a == "/VMC/Ext/Bone/Pos"]
        names = [p[0] for p in bones]
        assert sorted(names) == sorted(UNITY_PARENT) and len(names) == 21
        for p in bones:
            assert len(p) == 8 and all(isinstance(v, float) for v in p[1:])
            assert np.linalg.norm(p[4:]) == pytest.approx(1.0, abs=1e-6)


def _tpose_frames(sk):
    """Frame 0: livedance rest (arms hanging); frame 1: livedance T-pose (upper arms raised
    90° sideways about the forward axis)."""
    a = sk.zero_pose(2)
    rj = list(sk.rot_joints)
    for nm, deg in (("LeftArm", 90.0), ("RightArm", -90.0)):
        j = sk.index(nm)
        a[1, 3 + 3 * rj.index(j) + sk.orders[j].index("Z")] = np.radians(deg)
    pos = sk.fk(a)
    la, lf = sk.index("LeftArm"), sk.index("LeftForeArm")
    np.testing.assert_allclose((pos[1, lf] - pos[1, la]) / 0.29, [1, 0, 0], atol=1e-12)
    m = Motion(a, 60.0, 0.0, np.array(["C-1", "C-1"]), np.zeros(2), np.array([]))
    return MotionSource(m, sk, np.array([0.0, 0.5]), np.array([1, 2]), "C", 4)


def test_livedance_tpose_is_sent_as_identity_and_its_rest_lowers_the_arms():
    sk = canonical_skeleton()
    rest, tpose = _receive(_tpose_frames(sk))
    for p in (p for a, p in tpose if a == "/VMC/Ext/Bone/Pos"):
        np.testing.assert_allclose(np.abs(p[4:]), [0, 0, 0, 1], atol=1e-6, err_msg=p[0])
    _, rot, bones = _compose(rest)
    down = np.sqrt(0.5)
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        # upper arm: ±90° about Unity's Z; forearm and hand straight relative to it
        np.testing.assert_allclose(bones[f"{side}UpperArm"][3:], [0, 0, sign * down, down],
                                   atol=1e-6)
        for b in ("LowerArm", "Hand"):
            np.testing.assert_allclose(bones[f"{side}{b}"][3:], [0, 0, 0, 1], atol=1e-6)
        # the arm points down and the palm (T-pose: facing down, -Y) faces the body
        arm = rot[f"{side}UpperArm"] @ np.array([-sign, 0.0, 0.0])
        palm = rot[f"{side}Hand"] @ np.array([0.0, -1.0, 0.0])
        np.testing.assert_allclose(arm, [0, -1, 0], atol=1e-6)
        np.testing.assert_allclose(palm, [sign, 0, 0], atol=1e-6)


@pytest.mark.parametrize("root_on_floor", [True, False])
def test_recomposed_vmc_chain_reproduces_livedance_positions_and_bone_frames(root_on_floor):
    src, m, sk = _motion(n=12, seed=3)
    msgs = _receive(src, root_on_floor=root_on_floor)
    for i, bundle in enumerate(msgs):
        f = src.frame(i)
        pos, rot, _ = _compose(bundle)
        root = next(p for a, p in bundle if a == "/VMC/Ext/Root/Pos")
        if root_on_floor:
            assert root[2] == 0.0 and abs(root[1]) + abs(root[3]) > 0  # floor point, moving
        for b, jn in JOINT.items():
            j = sk.index(jn)
            W = f.rotations[j]
            # joint positions: the mirror of livedance's (float32 on the wire)
            np.testing.assert_allclose(pos[b], S @ f.positions[j], atol=2e-5, err_msg=b)
            if "Arm" in b or "Hand" in b:
                s = 1.0 if b.startswith("Left") else -1.0
                # the bone along its T-pose direction (outwards), the palm normal (down in
                # the T-pose) where livedance's hanging palm faces (inwards at rest)
                c = sk.children(j)[0]
                bone = (f.positions[c] - f.positions[j]) / np.linalg.norm(sk.offsets[c])
                np.testing.assert_allclose(rot[b] @ [-s, 0, 0], S @ bone, atol=2e-5)
                np.testing.assert_allclose(rot[b] @ [0, -1, 0], S @ W @ [-s, 0, 0], atol=2e-5)
            else:
                # rest frames are world-aligned in both conventions: the mirrored rotation
                np.testing.assert_allclose(rot[b], S @ W @ S, atol=2e-5, err_msg=b)
