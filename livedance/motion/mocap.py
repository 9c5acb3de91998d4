"""Plug-in-Gait markers → joint centres → segment frames → skeleton joint angles.

Joint centres (all vectorised over frames; marker radius 7 mm, default joint widths since the
capture has no subject measurements):

* pelvis frame from LFWT/RFWT (ASIS) and LBWT/RBWT (PSIS): +X left along the ASIS line, +Z
  forward towards the ASIS midpoint, +Y up;
* hip joint centres by the Harrington et al. (2007) regression in that frame, from pelvis width
  PW (inter-ASIS) and depth PD (ASIS to PSIS midpoints), in mm: 0.24 PD + 9.9 posterior,
  0.30 PW + 10.9 inferior, 0.33 PW + 7.3 lateral of the ASIS midpoint (the Davis / Plug-in-Gait
  regression needs leg length, which this capture lacks);
* knee, ankle: the lateral marker (KNE, ANK) moved medially by half the joint width plus the
  marker radius (57 mm, 42 mm) along the flexion axis, taken perpendicular to the foot
  (HEE→TOE) and the shank (KNE→ANK), which stay near 90° apart at any knee angle;
* elbow: ELB moved medially by 42 mm along the elbow flexion axis; where the arm is flexed the
  axis is solved exactly (the unit vector perpendicular to both the upper arm and the forearm
  from the resulting centre, a chord construction), towards full extension it is blended into
  the wrist bar's axis (where the shoulder–elbow–wrist plane degenerates);
* wrist: midpoint of WRA/WRB; hand end: FIN; toe: TOE; shoulder: SHO 50 mm down the thorax axis;
* the elbow is a hinge (the forearm frame shares the elbow flexion axis); forearm
  pronation/supination, seen by the wrist bar WRA−WRB, is carried by the wrist joint, which
  keeps every local rotation well below pi;
* spine: pelvis centre (mean of the pelvis markers, rigid in the pelvis frame), lower thorax
  (T10/STRN midpoint), neck base (C7/CLAV midpoint), head centre (mean of the 4 head markers).

Each rotating joint's world rotation maps its rest bone direction exactly onto the captured bone
direction, the twist about the bone coming from the segment's markers; the per-subject rest
offsets are the least-squares fixed offsets, so forward kinematics reproduces the joint centres
up to the variation of bone length through the capture (soft-tissue motion of the markers).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from livedance.data.c3d import MarkerData, MocapWarning
from livedance.errors import LivedanceError
from livedance.motion.rotations import continuous_euler, frame_from_axes
from livedance.motion.skeleton import Skeleton, canonical_skeleton

MARKER_RADIUS = 0.007
KNEE_OFFSET = 0.050 + MARKER_RADIUS
ANKLE_OFFSET = 0.035 + MARKER_RADIUS
ELBOW_OFFSET = 0.035 + MARKER_RADIUS
SHOULDER_DROP = 0.050

#: Markers the solver cannot do without (FIN may be missing: it is then synthesised).
REQUIRED = tuple(
    "LFHD RFHD LBHD RBHD C7 T10 CLAV STRN LSHO LELB LWRA LWRB RSHO RELB RWRA RWRB "
    "LFWT RFWT LBWT RBWT LKNE LANK LHEE LTOE LMT5 RKNE RANK RHEE RTOE RMT5".split())


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _medial(lateral_marker, proximal, distal, offset, side: float, fallback=None):
    """Joint centre = lateral marker moved by ``offset`` against the body-left flexion axis.

    Flexion axis = normal of the plane (proximal, marker, distal); ``side`` = +1 left, -1
    right.  ``fallback`` (unit, body-left axis) is blended in as the plane degenerates.
    """
    a = proximal - lateral_marker
    b = distal - lateral_marker
    n = np.cross(a, b)  # body-left for both sides when the joint flexes forward/backward
    s = np.linalg.norm(n, axis=-1, keepdims=True) / np.maximum(
        np.linalg.norm(a, axis=-1, keepdims=True) * np.linalg.norm(b, axis=-1, keepdims=True),
        1e-12)
    axis = _unit(n)
    if fallback is not None:
        # near full extension the plane normal may flip (hyperextension): align its sign with
        # the fallback there, and blend towards the fallback as the plane degenerates
        near = s < 0.3
        flip = near & (np.sum(axis * fallback, axis=-1, keepdims=True) < 0)
        axis = np.where(flip, -axis, axis)
        w = np.clip((s - 0.05) / 0.25, 0.0, 1.0)
        axis = _unit(w * axis + (1 - w) * fallback)
        # where the joint is clearly flexed, solve exactly for the lateral unit vector n that
        # is perpendicular to both bones from the joint centre M - offset n (a "chord" solution):
        # n.a = n.b = -offset, |n| = 1
        aa, bb = np.sum(a * a, -1), np.sum(b * b, -1)
        ab = np.sum(a * b, -1)
        det = aa * bb - ab ** 2
        ok = (s[..., 0] > 0.3) & (det > 1e-12)
        det = np.where(ok, det, 1.0)
        alpha = -offset * (bb - ab) / det
        beta = -offset * (aa - ab) / det
        inplane = alpha[..., None] * a + beta[..., None] * b
        rest = 1.0 - np.sum(inplane ** 2, -1)
        ok &= rest > 0.05
        gamma = np.sqrt(np.clip(rest, 0.0, None)) / np.maximum(np.linalg.norm(n, axis=-1), 1e-12)
        lat = inplane + (side * gamma)[..., None] * n
        # fade the exact solution in smoothly so the centre never jumps between the two
        w2 = (ok * np.clip((s[..., 0] - 0.3) / 0.2, 0.0, 1.0)
              * np.clip((rest - 0.05) / 0.2, 0.0, 1.0))[..., None]
        axis = _unit(w2 * side * lat + (1 - w2) * axis)
    lateral = side * axis
    return lateral_marker - offset * lateral, lateral


@dataclass
class JointCentres:
    """Joint-centre trajectories ``pos (n, J, 3)`` m and segment frames ``frames (n, J, 3, 3)``
    (world rotation of each rotating joint mapped from its rest frame; identity elsewhere)."""

    pos: np.ndarray
    world: np.ndarray
    names: list[str]
    root_frame: np.ndarray | None = None
    refs: dict | None = None


def joint_centres(m: MarkerData, skeleton: Skeleton | None = None) -> JointCentres:
    """Joint centres and joint world rotations from Plug-in-Gait markers (see module doc)."""
    sk = skeleton or canonical_skeleton()
    missing = [x for x in REQUIRED if x not in m]
    if missing:
        where = m.source or "markers"
        raise LivedanceError(f"{where}: missing required marker(s) {', '.join(missing)}")
    g = m.get
    # --- pelvis ------------------------------------------------------------------------------
    lasi, rasi, lpsi, rpsi = g("LFWT"), g("RFWT"), g("LBWT"), g("RBWT")
    asis = 0.5 * (lasi + rasi)
    psis = 0.5 * (lpsi + rpsi)
    pelvis = frame_from_axes(lasi - rasi, asis - psis, pa=0, sa=2)  # X left, Z forward
    pw = float(np.median(np.linalg.norm(lasi - rasi, axis=-1))) * 1000
    pd = float(np.median(np.linalg.norm(asis - psis, axis=-1))) * 1000
    hjc_l = np.array([0.33 * pw + 7.3, -(0.30 * pw + 10.9), -(0.24 * pd + 9.9)]) / 1000
    hjc_r = hjc_l * np.array([-1.0, 1.0, 1.0])
    lhip = asis + pelvis @ hjc_l
    rhip = asis + pelvis @ hjc_r
    root = 0.5 * (lhip + rhip)
    pcentre_local = np.mean(np.einsum("nji,nj->ni", pelvis,
                                      0.25 * (lasi + rasi + lpsi + rpsi) - root), axis=0)
    spine = root + pelvis @ pcentre_local
    # --- thorax & head ---------------------------------------------------------------------
    c7, clav, t10, strn = g("C7"), g("CLAV"), g("T10"), g("STRN")
    neck = 0.5 * (c7 + clav)
    spine1 = 0.5 * (t10 + strn)
    th_up = _unit(neck - spine1)
    th_fwd = 0.5 * (clav + strn) - 0.5 * (c7 + t10)
    th_left = _unit(np.cross(th_up, th_fwd))
    hl, hr = 0.5 * (g("LFHD") + g("LBHD")), 0.5 * (g("RFHD") + g("RBHD"))
    hf, hb = 0.5 * (g("LFHD") + g("RFHD")), 0.5 * (g("LBHD") + g("RBHD"))
    head = 0.5 * (hl + hr)
    head_left = _unit(hl - hr)
    head_up = _unit(np.cross(hf - hb, head_left))
    # --- legs ------------------------------------------------------------------------------
    pel_left = pelvis[..., 0]
    # knee and ankle flexion axis: perpendicular to the foot (heel -> toe) and the shank, which
    # stay near 90 degrees apart, so the axis is well defined at any knee angle
    l_kax = _unit(np.cross(g("LTOE") - g("LHEE"), g("LANK") - g("LKNE")))
    r_kax = _unit(np.cross(g("RTOE") - g("RHEE"), g("RANK") - g("RKNE")))
    lknee = g("LKNE") - KNEE_OFFSET * l_kax
    rknee = g("RKNE") + KNEE_OFFSET * r_kax
    lank = g("LANK") - ANKLE_OFFSET * l_kax
    rank = g("RANK") + ANKLE_OFFSET * r_kax
    ltoe, rtoe = g("LTOE"), g("RTOE")
    # --- arms ------------------------------------------------------------------------------
    lsho = g("LSHO") - SHOULDER_DROP * th_up
    rsho = g("RSHO") - SHOULDER_DROP * th_up
    lwr = 0.5 * (g("LWRA") + g("LWRB"))
    rwr = 0.5 * (g("RWRA") + g("RWRB"))
    lbar, rbar = g("LWRA") - g("LWRB"), g("RWRA") - g("RWRB")     # thumb side: forward at rest
    # fallback elbow axis where the arm is straight: perpendicular to forearm and wrist bar
    l_fb = _unit(np.cross(lbar, lwr - g("LELB")))
    r_fb = _unit(np.cross(rbar, rwr - g("RELB")))
    lelb, l_eax = _medial(g("LELB"), lsho, lwr, ELBOW_OFFSET, 1.0, l_fb)
    relb, r_eax = _medial(g("RELB"), rsho, rwr, ELBOW_OFFSET, -1.0, r_fb)
    lfin = g("LFIN") if "LFIN" in m else None
    rfin = g("RFIN") if "RFIN" in m else None
    if lfin is None or rfin is None:
        have = lfin if lfin is not None else rfin
        hand_len = (float(np.median(np.linalg.norm(have - (lwr if lfin is not None else rwr),
                                                   axis=-1))) if have is not None else 0.08)
        side = "LFIN" if lfin is None else "RFIN"
        if lfin is None:
            lfin = lwr + hand_len * _unit(lwr - lelb)
        if rfin is None:
            rfin = rwr + hand_len * _unit(rwr - relb)
        warnings.warn(f"{m.source or 'markers'}: marker {side} missing, hand end placed "
                      f"{hand_len * 1000:.0f} mm beyond the wrist along the forearm",
                      MocapWarning, stacklevel=2)
    # --- assemble positions in skeleton joint order ---------------------------------------
    head_top = head + 0.10 * head_up
    P = {
        "Hips": root, "LeftUpLeg": lhip, "LeftLeg": lknee, "LeftFoot": lank, "LeftToe": ltoe,
        "RightUpLeg": rhip, "RightLeg": rknee, "RightFoot": rank, "RightToe": rtoe,
        "Spine": spine, "Spine1": spine1, "Neck": neck, "Head": head, "HeadTop": head_top,
        "LeftShoulder": neck, "LeftArm": lsho, "LeftForeArm": lelb, "LeftHand": lwr,
        "LeftHandEnd": lfin, "RightShoulder": neck, "RightArm": rsho, "RightForeArm": relb,
        "RightHand": rwr, "RightHandEnd": rfin,
    }
    # twist references per rotating joint: (primary child, reference vector, reference axis)
    lfoot_ref = g("LMT5") - ltoe
    rfoot_ref = rtoe - g("RMT5")
    ref = {
        "Hips": None,
        "LeftUpLeg": (l_kax, 0), "LeftLeg": (l_kax, 0), "LeftFoot": (lfoot_ref, 0),
        "RightUpLeg": (r_kax, 0), "RightLeg": (r_kax, 0), "RightFoot": (rfoot_ref, 0),
        "Spine": (_unit(pel_left) + th_left, 0), "Spine1": (th_left, 0), "Neck": (head_left, 0),
        "Head": (head_left, 0),
        "LeftShoulder": (th_fwd, 2), "LeftArm": (l_eax, 0), "LeftForeArm": (l_eax, 0),
        "LeftHand": (lbar, 2),
        "RightShoulder": (th_fwd, 2), "RightArm": (-r_eax, 0), "RightForeArm": (-r_eax, 0),
        "RightHand": (rbar, 2),
    }
    names = sk.names
    pos = np.stack([P[nm] for nm in names], axis=1)
    refs = {names.index(k): v for k, v in ref.items() if v is not None}
    refs[names.index("Head")] = (head_left, 0, head_up)
    world = world_rotations(sk, pos, pelvis, refs)
    return JointCentres(pos, world, list(names), pelvis, refs)


def world_rotations(sk: Skeleton, target: np.ndarray, root_frame: np.ndarray, refs: dict,
                    chain: bool = False) -> np.ndarray:
    """World rotation of every joint: the rest bone direction is turned onto the captured one
    and the rest reference axis towards the segment's reference vector.

    ``chain=False`` aims each bone from the captured parent centre; ``chain=True`` aims it
    from the parent's forward-kinematics position under ``sk``'s offsets, so that bone-length
    errors do not accumulate down the chains.
    """
    n = len(target)
    world = np.broadcast_to(np.eye(3), (n, sk.n_joints, 3, 3)).copy()
    world[:, 0] = root_frame  # the rest pelvis frame is the identity
    fk = target.copy()
    for j in range(1, sk.n_joints):
        p = sk.parents[j]
        if chain:
            fk[:, j] = fk[:, p] + world[:, p] @ sk.offsets[j]
        if j not in refs:
            continue
        child = sk.children(j)[0]
        r = refs[j]
        rest_dir = sk.offsets[child]
        if len(r) == 3:  # explicit primary direction (the head)
            primary, rest_dir = r[2], np.array([0.0, 1.0, 0.0])
        else:
            primary = target[:, child] - (fk[:, j] if chain else target[:, j])
        rvec, ax = r[0], r[1]
        pa = int(np.argmax(np.abs(rest_dir)))
        f_rest = frame_from_axes(rest_dir[None], np.eye(3)[ax][None], pa=pa, sa=ax)[0]
        world[:, j] = frame_from_axes(primary, rvec, pa=pa, sa=ax) @ f_rest.T
    return world


def local_rotations(sk: Skeleton, world: np.ndarray) -> np.ndarray:
    """World rotations ``(n, J, 3, 3)`` → parent-relative local rotations."""
    local = world.copy()
    for j in range(1, sk.n_joints):
        local[:, j] = np.swapaxes(world[:, sk.parents[j]], -1, -2) @ world[:, j]
    return local


def fit_offsets(sk: Skeleton, jc: JointCentres, name: str) -> Skeleton:
    """Per-subject skeleton: least-squares fixed offsets ``W_parent^T (p_j - p_parent)``."""
    off = sk.offsets.copy()
    for j in range(1, sk.n_joints):
        p = sk.parents[j]
        d = jc.pos[:, j] - jc.pos[:, p]
        off[j] = np.mean(np.einsum("nji,nj->ni", jc.world[:, p], d), axis=0)
    # the end-site at HeadTop is constructed at 0.1 m; keep exact
    return sk.with_offsets(off, name)


def angles_from_rotations(sk: Skeleton, root: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Root translation ``(n, 3)`` and local rotations ``(n, J, 3, 3)`` → continuous pose
    frames ``(n, n_dof)`` (Euler channels unwrapped over time: no 2*pi jumps)."""
    n = len(root)
    out = np.empty((n, sk.n_dof))
    out[:, :3] = root
    for k, j in enumerate(sk.rot_joints):
        out[:, 3 + 3 * k: 6 + 3 * k] = continuous_euler(local[:, j], sk.orders[j])
    return out


@dataclass
class SolvedCapture:
    """A solved capture: subject ``skeleton``, pose frames ``angles (n, n_dof)``, the marker-based
    joint centres ``targets (n, J, 3)`` and the FK error per frame and joint ``error (n, J)`` m."""

    skeleton: Skeleton
    angles: np.ndarray
    targets: np.ndarray | None
    error: np.ndarray
    fps: float
    notes: tuple[str, ...] = ()

    @property
    def rms_error(self) -> float:
        return float(np.sqrt(np.mean(self.error ** 2)))


def solve(markers: MarkerData, name: str | None = None, skeleton: Skeleton | None = None
          ) -> SolvedCapture:
    """Markers → subject skeleton + joint angles, with the FK reconstruction error."""
    base = skeleton or canonical_skeleton()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MocapWarning)
        jc = joint_centres(markers, base)
    notes = tuple(str(w.message) for w in caught if issubclass(w.category, MocapWarning))
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    sk = fit_offsets(base, jc, name or (markers.source.stem if markers.source else "subject"))
    world = world_rotations(sk, jc.pos, jc.root_frame, jc.refs, chain=True)
    local = local_rotations(sk, world)
    angles = angles_from_rotations(sk, jc.pos[:, 0], local)
    fk = sk.fk(angles)
    err = np.linalg.norm(fk - jc.pos, axis=-1)
    return SolvedCapture(sk, angles, jc.pos, err, markers.fps, notes)


def average_skeleton(skeletons: list[Skeleton], name: str = "canonical") -> Skeleton:
    """Mean offsets over subjects, made left/right symmetric: the canonical skeleton."""
    if not skeletons:
        return canonical_skeleton()
    off = np.mean([s.offsets for s in skeletons], axis=0)
    mir = skeletons[0].mirror_index()
    flip = off[mir] * np.array([-1.0, 1.0, 1.0])
    off = 0.5 * (off + flip)
    sk = skeletons[0].with_offsets(off, name)
    sk.meta = {"subjects": [s.name for s in skeletons]}
    return sk
