"""Synthetic motion for the tests: a moving skeleton and Plug-in-Gait markers rigidly on it."""

from __future__ import annotations

import numpy as np

from livedance.motion.rotations import euler_to_matrix
from livedance.motion.skeleton import Skeleton, canonical_skeleton

PW, PD = 0.24, 0.16  # pelvis width and depth (m) of the synthetic subject


def _hjc_lateral() -> tuple[float, float, float]:
    pw, pd = PW * 1000, PD * 1000
    return (0.33 * pw + 7.3) / 1000, (0.30 * pw + 10.9) / 1000, (0.24 * pd + 9.9) / 1000


def synth_skeleton() -> Skeleton:
    """The canonical hierarchy with hips where the Harrington regression puts them."""
    sk = canonical_skeleton()
    off = sk.offsets.copy()
    lat, _, _ = _hjc_lateral()
    off[sk.index("LeftUpLeg")] = (lat, 0, 0)
    off[sk.index("RightUpLeg")] = (-lat, 0, 0)
    _, inf, post = _hjc_lateral()
    off[sk.index("Spine")] = (0.0, inf, post - PD / 2)  # mean of the pelvis markers
    return sk.with_offsets(off, "synth")


def synth_angles(sk: Skeleton, n: int = 240, fps: float = 80.0, spin_turns: float = 1.5,
                 seed: int = 0) -> np.ndarray:
    """Smooth pose frames: the root walks and spins ``spin_turns`` times, hips move in 3 DOF,
    knees/ankles/elbows are hinges (elbows always flexed), the rest wobbles a little."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fps
    a = np.zeros((n, sk.n_dof))
    a[:, 0] = 0.3 * np.sin(0.5 * t)
    a[:, 1] = 0.95 + 0.02 * np.sin(3 * t)
    a[:, 2] = 0.2 * t
    k = {int(j): i for i, j in enumerate(sk.rot_joints)}

    def ch(name: str, axis: str) -> int:
        j = sk.index(name)
        return 3 + 3 * k[j] + sk.orders[j].index(axis)

    a[:, ch("Hips", "Y")] = 2 * np.pi * spin_turns * t / t[-1]
    a[:, ch("Hips", "X")] = 0.1 * np.sin(2 * t)
    a[:, ch("Hips", "Z")] = 0.08 * np.sin(1.3 * t)
    for j in sk.rot_joints[1:]:
        nm = sk.names[j]
        ph = rng.uniform(0, 2 * np.pi, 3)
        fr = rng.uniform(0.5, 2.0, 3)
        if nm.endswith(("Leg", "Foot")) and "Up" not in nm:
            amp = {"X": 0.5 if nm.endswith("Leg") else 0.3, "Y": 0.0, "Z": 0.0}
        elif nm.endswith(("ForeArm", "Shoulder")):
            amp = {"X": 0.0, "Y": 0.0, "Z": 0.0}
        elif nm.endswith("Hand"):
            amp = {"X": 0.3, "Y": 0.0, "Z": 0.2}
        elif nm.endswith("UpLeg"):
            amp = {"X": 0.5, "Y": 0.2, "Z": 0.15}
        elif nm.endswith("Arm"):
            amp = {"X": 0.6, "Y": 0.3, "Z": 0.4}
        else:
            amp = {"X": 0.1, "Y": 0.1, "Z": 0.05}
        for i, ax in enumerate("XYZ"):
            a[:, ch(nm, ax)] += amp[ax] * np.sin(fr[i] * t + ph[i])
        if nm.endswith("Leg") and "Up" not in nm:
            a[:, ch(nm, "X")] = 0.6 + 0.5 * np.sin(fr[0] * t + ph[0])       # knee flexion
        if nm.endswith("ForeArm"):
            a[:, ch(nm, "X")] = -(0.9 + 0.5 * np.sin(fr[0] * t + ph[0]))     # elbow flexion
    return a


#: marker name → (segment joint, offset from that joint in the rest pose, in m)
def _marker_layout(sk: Skeleton) -> dict[str, tuple[str, tuple[float, float, float]]]:
    lat, inf, post = _hjc_lateral()
    sho = sk.offsets[sk.index("LeftArm")]
    lay = {
        "LFHD": ("Head", (0.07, 0.0, 0.08)), "RFHD": ("Head", (-0.07, 0.0, 0.08)),
        "LBHD": ("Head", (0.07, 0.0, -0.08)), "RBHD": ("Head", (-0.07, 0.0, -0.08)),
        "C7": ("Neck", (0.0, 0.0, -0.07)), "CLAV": ("Neck", (0.0, 0.0, 0.07)),
        "T10": ("Spine1", (0.0, 0.0, -0.10)), "STRN": ("Spine1", (0.0, 0.0, 0.10)),
        "RBAC": ("Spine1", (-0.07, 0.10, -0.10)),
        "LFWT": ("Hips", (PW / 2, inf, post)), "RFWT": ("Hips", (-PW / 2, inf, post)),
        "LBWT": ("Hips", (0.05, inf, post - PD)), "RBWT": ("Hips", (-0.05, inf, post - PD)),
    }
    _ = lat
    for s, x in (("L", 1.0), ("R", -1.0)):
        side = "Left" if s == "L" else "Right"
        lay.update({
            f"{s}SHO": ("Neck", (x * sho[0], 0.05, 0.0)),
            f"{s}UPA": (f"{side}Arm", (x * 0.05, -0.15, 0.0)),
            f"{s}ELB": (f"{side}ForeArm", (x * 0.042, 0.0, 0.0)),
            f"{s}FRM": (f"{side}ForeArm", (x * 0.03, -0.12, 0.02)),
            f"{s}WRA": (f"{side}Hand", (0.0, 0.0, 0.03)),
            f"{s}WRB": (f"{side}Hand", (0.0, 0.0, -0.03)),
            f"{s}FIN": (f"{side}HandEnd", (0.0, 0.0, 0.0)),
            f"{s}THI": (f"{side}UpLeg", (x * 0.07, -0.2, 0.0)),
            f"{s}KNE": (f"{side}Leg", (x * 0.057, 0.0, 0.0)),
            f"{s}SHN": (f"{side}Leg", (x * 0.05, -0.2, 0.02)),
            f"{s}ANK": (f"{side}Foot", (x * 0.042, 0.0, 0.0)),
            f"{s}HEE": (f"{side}Foot", (0.0, -0.05, -0.06)),
            f"{s}TOE": (f"{side}Toe", (0.0, 0.0, 0.0)),
            f"{s}MT5": (f"{side}Toe", (x * 0.04, 0.0, -0.03)),
        })
    return lay


def synth_markers(sk: Skeleton, angles: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Markers ``(n, m, 3)`` m rigidly attached to the segments of the moving skeleton.

    A marker located at a joint moves with the segment proximal to it (ELB on the elbow moves
    with the upper arm, ANK with the shank), except the heel (foot) and C7/CLAV/SHO (thorax).
    """
    pos, world = sk.fk(angles, return_rotations=True)
    lay = _marker_layout(sk)
    # which segment's rotation carries the marker: the joint's parent for joint-located markers
    carrier = {"ForeArm": "Arm", "Leg": "UpLeg", "Foot": "Leg", "Toe": "Foot", "HandEnd": "Hand"}
    labels, out = [], []
    for name, (joint, off) in lay.items():
        j = sk.index(joint)
        rot_j = j
        for suffix, parent in carrier.items():
            if joint.endswith(suffix) and not (suffix == "Leg" and joint.endswith("UpLeg")):
                side = "Left" if joint.startswith("Left") else "Right"
                rot_j = sk.index(side + parent)
                break
        if name[1:] == "HEE":
            rot_j = j                      # the heel moves with the foot
        if name in ("C7", "CLAV") or name[1:] == "SHO":
            rot_j = sk.index("Spine1")     # on the thorax
        out.append(pos[:, j] + np.einsum("nij,j->ni", world[:, rot_j], np.asarray(off)))
        labels.append(name)
    return labels, np.stack(out, axis=1)


def rotate_about_y(x: np.ndarray, ang: float) -> np.ndarray:
    return x @ euler_to_matrix(np.array([0.0, ang, 0.0]), "XYZ").T
