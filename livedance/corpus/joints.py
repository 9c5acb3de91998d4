"""The 17-marker joint set of ``livedance capture`` (thesis §3.1: markers at the joints,
:data:`livedance.capture.markers.JOINT_SET`) solved to livedance's skeleton.

The thesis captured about 15 colour markers placed at or around the joints (Fig. 3.1) and fitted
a body model to them (§3.2.2).  The corpus reader's solver (:mod:`livedance.motion.mocap`) needs
the 41-marker Plug-in-Gait set; this module computes the same 24 joint centres and segment
frames from the joint set, then hands them to that solver's public steps (least-squares
bone offsets, world and local rotations, continuous Euler angles), so a captured take becomes a
:class:`~livedance.motion.mocap.SolvedCapture` like any Vicon capture.  A manifest take selects
it with ``"markers": "joints"`` (docs/corpus.md).

Joint centres from the joint set (Y up, metres; constants are medians measured on the ChoreoNet
captures against the Plug-in-Gait centres):

* pelvis frame, hip centres (Harrington regression), root and pelvis centre: as Plug-in-Gait
  with the sacrum marker SACR in place of the two PSIS markers;
* thorax frame: left along RSHO -> LSHO, up from the pelvis centre to C7; the neck base is
  10 cm in front of C7, the lower thorax 40 % of the way from the pelvis centre to the neck and
  7 cm forward;
* head: HEAD is a marker on top of the head (a cap); the head centre is 10 cm below it towards
  the neck; the head's twist follows the thorax (one head marker cannot show it);
* shoulder centre 5 cm below SHO along the thorax axis; elbow: ELB moved 42 mm medially along
  the elbow flexion axis (normal of the shoulder-elbow-wrist plane, blended into the thorax's
  left axis as the arm straightens); wrist: WRA; hand end 8 cm beyond the wrist along the
  forearm;
* knee and ankle: KNE and ANK moved medially (57 mm, 42 mm) along the knee flexion axis, normal
  to the foot (ANK -> TOE) and the shank; toe: TOE.
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from livedance.capture.markers import JOINT_SET
from livedance.data.c3d import MarkerData, MocapWarning, read_c3d
from livedance.errors import LivedanceError
from livedance.motion.mocap import (
    ANKLE_OFFSET,
    ELBOW_OFFSET,
    KNEE_OFFSET,
    SHOULDER_DROP,
    JointCentres,
    SolvedCapture,
    angles_from_rotations,
    fit_offsets,
    local_rotations,
    world_rotations,
)
from livedance.motion.rotations import frame_from_axes
from livedance.motion.skeleton import Skeleton, canonical_skeleton

NECK_FORWARD = 0.10
SPINE1_FRACTION, SPINE1_FORWARD = 0.40, 0.07
HEAD_TOP = 0.10
HAND_LENGTH = 0.08


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _elbow(elb, sho, wr, side: float, fallback):
    """Elbow centre and its body-left flexion axis: ELB moved medially by ``ELBOW_OFFSET``
    along the normal of the shoulder-elbow-wrist plane, blended into ``fallback`` (the
    thorax's left axis) as the arm straightens and that plane degenerates."""
    a, b = sho - elb, wr - elb
    n = np.cross(a, b)
    s = np.linalg.norm(n, axis=-1, keepdims=True) / np.maximum(
        np.linalg.norm(a, axis=-1, keepdims=True) * np.linalg.norm(b, axis=-1, keepdims=True),
        1e-12)
    axis = _unit(n)
    flip = np.sum(axis * fallback, axis=-1, keepdims=True) < 0
    axis = np.where(flip & (s < 0.3), -axis, axis)
    w = np.clip((s - 0.05) / 0.25, 0.0, 1.0)
    axis = _unit(w * axis + (1 - w) * fallback)
    return elb - ELBOW_OFFSET * side * axis, axis


def joint_centres_from_joint_markers(m: MarkerData, skeleton: Skeleton | None = None
                                     ) -> JointCentres:
    """Joint centres and segment frames from the 17-marker joint set (see the module doc)."""
    sk = skeleton or canonical_skeleton()
    missing = [x for x in JOINT_SET if x not in m]
    if missing:
        raise LivedanceError(f"{m.source or 'markers'}: missing joint marker(s) "
                             f"{', '.join(missing)} (the joint set is {' '.join(JOINT_SET)})")
    g = m.get
    lasi, rasi, sacr = g("LFWT"), g("RFWT"), g("SACR")
    asis = 0.5 * (lasi + rasi)
    pelvis = frame_from_axes(lasi - rasi, asis - sacr, pa=0, sa=2)
    pw = float(np.median(np.linalg.norm(lasi - rasi, axis=-1))) * 1000
    pd = float(np.median(np.linalg.norm(asis - sacr, axis=-1))) * 1000
    hjc_l = np.array([0.33 * pw + 7.3, -(0.30 * pw + 10.9), -(0.24 * pd + 9.9)]) / 1000
    hjc_r = hjc_l * np.array([-1.0, 1.0, 1.0])
    lhip, rhip = asis + pelvis @ hjc_l, asis + pelvis @ hjc_r
    root = 0.5 * (lhip + rhip)
    pcentre_local = np.mean(np.einsum("nji,nj->ni", pelvis, 0.5 * (asis + sacr) - root), axis=0)
    spine = root + pelvis @ pcentre_local
    # thorax
    c7 = g("C7")
    th_up = _unit(c7 - spine)
    th_fwd = _unit(np.cross(g("LSHO") - g("RSHO"), th_up))
    th_left = np.cross(th_up, th_fwd)
    neck = c7 + NECK_FORWARD * th_fwd
    spine1 = spine + SPINE1_FRACTION * (neck - spine) + SPINE1_FORWARD * th_fwd
    th_up = _unit(neck - spine1)
    head_top = g("HEAD")
    head_up = _unit(head_top - neck)
    head = head_top - HEAD_TOP * head_up
    # legs
    l_kax = _unit(np.cross(g("LTOE") - g("LANK"), g("LANK") - g("LKNE")))
    r_kax = _unit(np.cross(g("RTOE") - g("RANK"), g("RANK") - g("RKNE")))
    lknee, rknee = g("LKNE") - KNEE_OFFSET * l_kax, g("RKNE") + KNEE_OFFSET * r_kax
    lank, rank = g("LANK") - ANKLE_OFFSET * l_kax, g("RANK") + ANKLE_OFFSET * r_kax
    # arms
    lsho, rsho = g("LSHO") - SHOULDER_DROP * th_up, g("RSHO") - SHOULDER_DROP * th_up
    lwr, rwr = g("LWRA"), g("RWRA")
    lelb, l_eax = _elbow(g("LELB"), lsho, lwr, 1.0, th_left)
    relb, r_eax = _elbow(g("RELB"), rsho, rwr, -1.0, th_left)
    lfin = lwr + HAND_LENGTH * _unit(lwr - lelb)
    rfin = rwr + HAND_LENGTH * _unit(rwr - relb)
    P = {
        "Hips": root, "LeftUpLeg": lhip, "LeftLeg": lknee, "LeftFoot": lank, "LeftToe": g("LTOE"),
        "RightUpLeg": rhip, "RightLeg": rknee, "RightFoot": rank, "RightToe": g("RTOE"),
        "Spine": spine, "Spine1": spine1, "Neck": neck, "Head": head, "HeadTop": head_top,
        "LeftShoulder": neck, "LeftArm": lsho, "LeftForeArm": lelb, "LeftHand": lwr,
        "LeftHandEnd": lfin, "RightShoulder": neck, "RightArm": rsho, "RightForeArm": relb,
        "RightHand": rwr, "RightHandEnd": rfin,
    }
    ref = {
        "LeftUpLeg": (l_kax, 0), "LeftLeg": (l_kax, 0), "LeftFoot": (l_kax, 0),
        "RightUpLeg": (r_kax, 0), "RightLeg": (r_kax, 0), "RightFoot": (r_kax, 0),
        "Spine": (_unit(pelvis[..., 0]) + th_left, 0), "Spine1": (th_left, 0),
        "Neck": (th_left, 0),
        "LeftShoulder": (th_fwd, 2), "LeftArm": (l_eax, 0), "LeftForeArm": (l_eax, 0),
        "LeftHand": (l_eax, 0),
        "RightShoulder": (th_fwd, 2), "RightArm": (r_eax, 0), "RightForeArm": (r_eax, 0),
        "RightHand": (r_eax, 0),
    }
    names = sk.names
    pos = np.stack([P[nm] for nm in names], axis=1)
    refs = {names.index(k): v for k, v in ref.items()}
    refs[names.index("Head")] = (th_left, 0, head_up)
    world = world_rotations(sk, pos, pelvis, refs)
    return JointCentres(pos, world, list(names), pelvis, refs)


def solve_joint_markers(markers: MarkerData, name: str | None = None,
                        skeleton: Skeleton | None = None) -> SolvedCapture:
    """Joint markers -> subject skeleton + joint angles, with the FK reconstruction error
    (the steps of :func:`livedance.motion.mocap.solve` on the joint-set centres)."""
    base = skeleton or canonical_skeleton()
    jc = joint_centres_from_joint_markers(markers, base)
    sk = fit_offsets(base, jc, name or (markers.source.stem if markers.source else "subject"))
    world = world_rotations(sk, jc.pos, jc.root_frame, jc.refs, chain=True)
    angles = angles_from_rotations(sk, jc.pos[:, 0], local_rotations(sk, world))
    err = np.linalg.norm(sk.fk(angles) - jc.pos, axis=-1)
    return SolvedCapture(sk, angles, jc.pos, err, markers.fps)


def solve_joint_capture(path: str | os.PathLike) -> SolvedCapture:
    """Read a joint-set C3D (e.g. written by ``livedance capture track``) and solve it; gaps
    are filled by the reader (and reported in ``notes``)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MocapWarning)
        markers = read_c3d(path, required=JOINT_SET)
        solved = solve_joint_markers(markers)
    notes = tuple(dict.fromkeys(str(w.message) for w in caught
                                if issubclass(w.category, MocapWarning)))
    for n in notes:
        warnings.warn(n, MocapWarning, stacklevel=2)
    solved.notes = notes
    return solved


def joint_markers_from_plug_in_gait(m: MarkerData) -> MarkerData:
    """The joint set derived from a 41-marker Plug-in-Gait capture (for validation): the PiG
    markers of the same name, SACR = midpoint of LBWT and RBWT, HEAD = 10 cm above the centre
    of the four head markers along the head's up axis (the skeleton's HeadTop)."""
    g = m.get
    hl, hr = 0.5 * (g("LFHD") + g("LBHD")), 0.5 * (g("RFHD") + g("RBHD"))
    hf, hb = 0.5 * (g("LFHD") + g("RFHD")), 0.5 * (g("LBHD") + g("RBHD"))
    centre = 0.5 * (hl + hr)
    up = _unit(np.cross(hf - hb, _unit(hl - hr)))
    derived = {"HEAD": centre + HEAD_TOP * up, "SACR": 0.5 * (g("LBWT") + g("RBWT"))}
    xyz = np.stack([derived[n] if n in derived else g(n) for n in JOINT_SET], axis=1)
    return MarkerData(list(JOINT_SET), xyz, m.fps, m.source, m.subject)
