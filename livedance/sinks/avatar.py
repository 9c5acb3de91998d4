"""Shaded mannequin renderer of a skeleton (moderngl), headless (EGL) or in a pygame window.

The skeleton is generic: ``parents`` (``(n_joints,)`` ints, −1 for the root) and, per frame,
joint world positions ``(n_joints, 3)`` in metres with Y up.  Optional joint ``names`` let the
renderer recognise body parts (head, neck, spine, shoulders, elbows, wrists, hands, hips, knees,
ankles, toes; BVH/CMU, Plug-in-Gait and ``l_knee``-style names are understood) and give them
sensible radii, a torso volume, a head with a nose showing where the dancer faces, and feet with
a floor-contact cue.  Without names every bone is a capsule of the same radius and the highest
leaf gets a head.

Geometry is one instanced unit-sphere mesh split at its equator: each instance is a tapered
capsule with an elliptical cross-section (bones, joint balls, torso, head, nose), so the whole
figure is one draw call (plus one for its shadow pass); the floor is one grid, the sky one strip,
the shadow and the contact cues one quad each.  No per-vertex Python: per frame the CPU computes
``(n_instances, 21)`` floats with a few matrix products.

Rendering, tuned for a software rasteriser (Mesa llvmpipe): soft key/fill/rim lighting with a
hemispheric ambient and gentle tone mapping; a box-filtered (anti-aliased) checker floor with
fog into a sky gradient; a soft floor shadow of the key light (a low-resolution coverage mask
of the body seen from the light, tent-filtered); a contact glow and darkening under planted
feet; silhouette anti-aliasing (``AvatarStyle.aa``: ``"edge"`` fades the silhouette over
~1.5 px with the figure drawn far to near, ``"msaa"``/``"ssaa"`` multi/super-sample a box around
the figure); a camera that orbits a target following the dancer with exponential smoothing.
There is no self-shadowing on the body.

Headless rendering uses an EGL context (``libegl1``, ``libgl1-mesa-dri`` on Debian/Ubuntu);
:class:`AvatarWindow` opens a pygame OpenGL window (needs a display; ``xvfb-run`` works).

>>> r = AvatarRenderer(parents, names, size=(1280, 720))            # doctest: +SKIP
>>> rgb = r.render(positions, caption="fig 3  beat 2")               # (720, 1280, 3) uint8
"""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from livedance.errors import LivedanceError, atomic_output, check_output_path
from livedance.sinks import shaders

__all__ = [
    "AvatarRenderer",
    "AvatarStyle",
    "AvatarWindow",
    "Camera",
    "BodyLayout",
    "classify_joints",
    "create_headless_context",
]

# ---------------------------------------------------------------------------------------------
# body parts

#: Joint categories recognised from names.
CATEGORIES = (
    "pelvis", "spine", "neck", "head", "head_end", "clavicle", "shoulder", "elbow", "wrist",
    "hand_end", "hip", "knee", "ankle", "toe", "other",
)

# (regex on the side-stripped lower-case name, category); first match wins.
_NAME_RULES: list[tuple[str, str]] = [
    (r"head.*(end|top|site|tip)|(top|end).*head|^lfhd$|^rfhd$", "head_end"),
    (r"head|skull", "head"),
    (r"neck|^c7$", "neck"),
    (r"toe|foot.*(end|tip)|^mt5$|ball", "toe"),
    (r"foot|ankle|heel|^ank$|^hee$", "ankle"),
    (r"upleg|upperleg|thigh|femur", "hip"),
    (r"knee|shin|lowleg|lowerleg|^leg$|tibia|^kne$", "knee"),
    (r"finger|thumb|hand.*(end|tip)|^fin$|index|middle|pinky|ring", "hand_end"),
    (r"hand|wrist|^wr[ab]$|^wra$", "wrist"),
    (r"forearm|elbow|lowarm|lowerarm|^elb$|radius|ulna", "elbow"),
    (r"collar|clavicle|clav|scapula", "clavicle"),
    (r"shoulder|uparm|upperarm|humerus|^arm$|^sho$", "shoulder"),
    (r"hips|pelvis|root|^hip$", "pelvis"),
    (r"spine|chest|back|abdomen|torso|waist|thorax|lumbar|strn|t10", "spine"),
]


def _split_side(name: str) -> tuple[str, int]:
    """``(part name, side)`` with side +1 left, −1 right, 0 none."""
    spaced = re.sub(r"([a-z0-9])([A-Z])", r"\1_\2", name)
    tokens = [t for t in re.split(r"[^A-Za-z0-9]+", spaced) if t]
    low = [t.lower() for t in tokens]
    side = 0
    rest: list[str] = []
    for lt in low:
        if lt in ("left", "l", "lft"):
            side = 1
        elif lt in ("right", "r", "rgt", "rt"):
            side = -1
        else:
            if lt.startswith("left"):
                side, lt = 1, lt[4:]
            elif lt.startswith("right"):
                side, lt = -1, lt[5:]
            rest.append(lt)
    if side == 0 and rest and len(rest[0]) > 1 and rest[0][0] in "lr":
        # glued prefixes: lshoulder, rknee, LSHO (but not 'root', 'radius', 'ring', 'leg')
        cand = rest[0][1:]
        if any(re.search(p, cand) for p, c in _NAME_RULES if c not in ("pelvis",)) and not any(
            re.search(p, rest[0]) for p, _ in _NAME_RULES if _ != "other"
        ):
            side = 1 if rest[0][0] == "l" else -1
            rest[0] = cand
    return "".join(rest), side


def classify_joints(names: Sequence[str], parents: Sequence[int]) -> tuple[list[str], np.ndarray]:
    """Body-part category of every joint and its side (+1 left, −1 right, 0 centre).

    Categories are those of :data:`CATEGORIES`; an unrecognised name is ``'other'``.  Topology
    settles ambiguous names: a 'hand' below a wrist is a hand end, a 'foot' below an ankle a toe,
    a side-less 'hip' below the pelvis with a side-less sibling stays the pelvis.
    """
    cats: list[str] = []
    sides = np.zeros(len(names), dtype=np.int64)
    for j, nm in enumerate(names):
        part, side = _split_side(str(nm))
        cat = "other"
        for pat, c in _NAME_RULES:
            if re.search(pat, part):
                cat = c
                break
        if cat == "pelvis" and side != 0:
            cat = "hip"
        p = parents[j]
        pc = cats[p] if 0 <= p < j else None
        if cat == "wrist" and pc == "wrist":
            cat = "hand_end"
        if cat == "ankle" and pc == "ankle":
            cat = "toe"
        if cat == "head" and pc == "head":
            cat = "head_end"
        if cat == "shoulder" and pc == "shoulder":
            cats[p] = "clavicle"  # CMU: LeftShoulder (clavicle) -> LeftArm (shoulder)
        cats.append(cat)
        sides[j] = side
    return cats, sides


# radii (m, for a 1.75 m body) of the bone whose *parent* joint has this category:
# (radius at parent, radius at child)
_BONE_RADII = {
    "shoulder": (0.050, 0.040),   # upper arm
    "elbow": (0.040, 0.030),      # forearm
    "wrist": (0.034, 0.026),      # hand
    "hip": (0.080, 0.056),        # thigh
    "knee": (0.056, 0.042),       # shin
    "ankle": (0.042, 0.030),      # foot
    "neck": (0.048, 0.048),       # neck
    "clavicle": (0.048, 0.052),
}
_JOINT_BALL = {  # radius of the ball drawn at a joint of this category
    "shoulder": 0.056, "elbow": 0.044, "wrist": 0.034, "hip": 0.052, "knee": 0.060,
    "ankle": 0.046, "neck": 0.050, "hand_end": 0.026, "toe": 0.030,
}


@dataclass
class AvatarStyle:
    """Colours (sRGB 0..1), light strengths and geometry detail of the rendering."""

    skin: tuple[float, float, float] = (0.86, 0.68, 0.54)
    shirt: tuple[float, float, float] = (0.20, 0.38, 0.72)
    trousers: tuple[float, float, float] = (0.18, 0.19, 0.24)
    joints: tuple[float, float, float] = (0.92, 0.90, 0.86)
    shoes: tuple[float, float, float] = (0.12, 0.10, 0.10)
    left_tint: float = 0.0            # >0 lightens the dancer's left limbs (side reading)
    floor_a: tuple[float, float, float] = (0.74, 0.72, 0.69)
    floor_b: tuple[float, float, float] = (0.60, 0.58, 0.56)
    tile: float = 0.5                 # checker square (m)
    bg_top: tuple[float, float, float] = (0.30, 0.36, 0.46)
    bg_bottom: tuple[float, float, float] = (0.78, 0.78, 0.80)
    contact: tuple[float, float, float] = (1.0, 0.55, 0.15)
    key: float = 2.3
    fill: float = 0.55
    rim: float = 0.9
    ambient: float = 0.45
    segments: int = 16                # around each capsule
    rings: int = 5                    # per hemisphere
    shadow_size: int = 256
    aa: str = "edge"                  # figure anti-aliasing: "edge" (silhouette fade, cheapest),
    #                                   "msaa" / "ssaa" (multi/super-sampled figure box), "none"
    samples: int = 4                  # samples per pixel for "msaa" (2 or 4); "ssaa" is 2x2


def _lin(c: Sequence[float]) -> np.ndarray:
    """sRGB-ish colour → linear (the shaders encode with gamma 2.0)."""
    return np.power(np.asarray(c, dtype=np.float64), 2.0)


@dataclass
class BodyLayout:
    """How the primitives of the mannequin are made from joint positions (all linear maps).

    For ``n`` instances and ``J`` joints: endpoints ``a = Wa @ P``, ``b = Wb @ P``, side hints
    ``sa = Sa @ P``, ``sb = Sb @ P`` (``(n, J)`` each), radii ``ra``, ``rb`` ``(n, 3)`` (m:
    across-side, cap length, across-front), colours ``col`` ``(n, 3)`` linear RGB.  ``head`` /
    ``nose`` index the instances placed non-linearly (head without a head-end joint, nose).
    """

    Wa: np.ndarray
    Wb: np.ndarray
    Sa: np.ndarray
    Sb: np.ndarray
    ra: np.ndarray
    rb: np.ndarray
    col: np.ndarray
    scale: float
    feet: list[list[int]] = field(default_factory=list)   # joints of each foot
    head_joint: int = -1
    neck_joint: int = -1
    head_inst: int = -1           # instance to place above head_joint (no head-end joint)
    nose_inst: int = -1
    head_radius: float = 0.1
    left_right: tuple[int, int, int, int] | None = None   # l_sho, r_sho, l_hip, r_hip
    root: int = 0

    @property
    def n(self) -> int:
        return len(self.ra)

    def instances(self, P: np.ndarray) -> np.ndarray:
        """``(n, 21)`` float32 instance data for joint positions ``P`` ``(J, 3)``."""
        P = np.asarray(P, dtype=np.float64)
        a, b = self.Wa @ P, self.Wb @ P
        sa, sb = self.Sa @ P, self.Sb @ P
        if self.head_inst >= 0 or self.nose_inst >= 0:
            up = np.array([0.0, 1.0, 0.0])
            if self.head_joint >= 0 and self.neck_joint >= 0:
                d = P[self.head_joint] - P[self.neck_joint]
                nd = np.linalg.norm(d)
                up = d / nd if nd > 1e-9 else up
            if self.head_inst >= 0:
                c = P[self.head_joint] + up * (0.55 * self.head_radius)
                a[self.head_inst] = c - up * 0.15 * self.head_radius
                b[self.head_inst] = c + up * 0.15 * self.head_radius
            if self.nose_inst >= 0:
                h = self.head_inst if self.head_inst >= 0 else self._head_capsule
                c = 0.5 * (a[h] + b[h])
                fwd = self.facing(P)
                fwd = fwd - up * np.dot(fwd, up)
                nf = np.linalg.norm(fwd)
                fwd = fwd / nf if nf > 1e-9 else np.array([0.0, 0.0, 1.0])
                tip = c + fwd * 0.92 * self.head_radius - up * 0.1 * self.head_radius
                a[self.nose_inst] = tip
                b[self.nose_inst] = tip
        out = np.empty((self.n, 21), dtype=np.float32)
        out[:, 0:3] = a
        out[:, 3:6] = b
        out[:, 6:9] = self.ra
        out[:, 9:12] = self.rb
        out[:, 12:15] = sa
        out[:, 15:18] = sb
        out[:, 18:21] = self.col
        return out

    _head_capsule: int = -1

    def facing(self, P: np.ndarray) -> np.ndarray:
        """Horizontal facing direction (unit ``(3,)``) from the shoulders/hips, else +Z."""
        if self.left_right is None:
            return np.array([0.0, 0.0, 1.0])
        ls, rs, lh, rh = self.left_right
        left = (P[ls] - P[rs]) + (P[lh] - P[rh])
        f = np.cross(left, [0.0, 1.0, 0.0])
        f[1] = 0.0
        n = np.linalg.norm(f)
        return f / n if n > 1e-9 else np.array([0.0, 0.0, 1.0])


def _children(parents: np.ndarray) -> list[list[int]]:
    ch: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            ch[p].append(j)
    return ch


def _tree_path_length(parents: np.ndarray, P: np.ndarray, i: int, j: int) -> float:
    def chain(k):
        out = [k]
        while parents[k] >= 0:
            k = parents[k]
            out.append(k)
        return out

    ci, cj = chain(i), chain(j)
    common = next(k for k in ci if k in set(cj))
    path = ci[: ci.index(common) + 1] + cj[: cj.index(common)][::-1]
    return float(sum(np.linalg.norm(P[path[k + 1]] - P[path[k]]) for k in range(len(path) - 1)))


def build_layout(
    parents: np.ndarray,
    names: Sequence[str] | None,
    rest: np.ndarray,
    style: AvatarStyle,
    scale: float | None = None,
) -> BodyLayout:
    """Make the :class:`BodyLayout` of a skeleton from one pose ``rest`` ``(J, 3)`` (sizes)."""
    J = len(parents)
    ch = _children(parents)
    leaves = [j for j in range(J) if not ch[j]]
    roots = [j for j in range(J) if parents[j] < 0]
    if names is not None:
        cats, sides = classify_joints(names, parents)
    else:
        cats, sides = ["other"] * J, np.zeros(J, dtype=np.int64)
    known = sum(c != "other" for c in cats) >= max(4, J // 3)
    if not known:
        cats = ["other"] * J

    # body scale from the head-to-foot path through the tree (1.62 m for a 1.75 m body)
    if scale is None:
        top = int(np.argmax(rest[:, 1]))
        bottom = int(np.argmin(rest[:, 1]))
        if top != bottom:
            scale = _tree_path_length(parents, rest, top, bottom) / 1.62
        else:
            scale = 1.0
        if scale > 10.0:
            raise LivedanceError(
                f"skeleton is {1.62 * scale:.0f} units from head to foot: joint positions must "
                "be in metres (divide millimetres by 1000)")
        scale = float(np.clip(scale, 0.05, 10.0))
    s = scale

    skin, shirt, trousers = _lin(style.skin), _lin(style.shirt), _lin(style.trousers)
    jcol, shoes = _lin(style.joints), _lin(style.shoes)

    rows: list[dict] = []

    def add(wa, wb, ra, rb, col, sa=None, sb=None):
        def vec(w):
            v = np.zeros(J)
            if w is not None:
                for k, x in w.items():
                    v[k] += x
            return v

        rows.append(dict(Wa=vec(wa), Wb=vec(wb), Sa=vec(sa), Sb=vec(sb),
                         ra=np.asarray(ra, float), rb=np.asarray(rb, float),
                         col=np.asarray(col, float)))
        return len(rows) - 1

    def tint(col, side):
        if side > 0 and style.left_tint > 0:
            return col + (1.0 - col) * style.left_tint
        return col

    def find(cat, side=None):
        for j in range(J):
            if cats[j] == cat and (side is None or sides[j] == side):
                return j
        return -1

    lsho, rsho = find("shoulder", 1), find("shoulder", -1)
    lhip, rhip = find("hip", 1), find("hip", -1)
    neck, head = find("neck"), find("head")
    has_torso = min(lsho, rsho, lhip, rhip) >= 0
    torso_cats = {"pelvis", "spine", "clavicle"}
    layout_extra: dict = {}

    limb_cat = {"shoulder": "arm", "elbow": "arm", "wrist": "arm", "hip": "leg", "knee": "leg",
                "ankle": "leg"}
    # bones
    for j in range(J):
        p = parents[j]
        if p < 0:
            continue
        pc, cc = cats[p], cats[j]
        if pc == "other" or cc == "other":
            if known and (pc in torso_cats or cc in torso_cats) and has_torso:
                continue
            r = 0.035 * s
            add({p: 1}, {j: 1}, (r, r, r), (r, r, r), skin)
            continue
        if pc in torso_cats and has_torso and cc not in ("neck",):
            continue  # covered by the torso volume
        if pc == "head":
            continue
        if pc in torso_cats and cc == "neck" and has_torso:
            r0 = 0.045 * s
            add({p: 0.3, j: 0.7}, {j: 1}, (r0, r0, r0), (r0, r0, r0), skin)
            continue
        r0, r1 = _BONE_RADII.get(pc, (0.04, 0.035))
        r0, r1 = r0 * s, r1 * s
        kind = limb_cat.get(pc)
        col = skin
        if kind == "leg":
            col = trousers if pc in ("hip", "knee") else shoes
        if pc == "ankle":
            # foot: flattened, wider across
            add({p: 1}, {j: 1}, (r0 * 1.15, r0, r0 * 0.8), (r1 * 1.2, r1, r1 * 0.75),
                tint(shoes, sides[j]), sa={lhip: 1, rhip: -1} if lhip >= 0 <= rhip else None,
                sb={lhip: 1, rhip: -1} if lhip >= 0 <= rhip else None)
            continue
        if pc == "shoulder" and has_torso:
            col = shirt  # short sleeve: upper arm in shirt colour
        add({p: 1}, {j: 1}, (r0, r0, r0), (r1, r1, r1), tint(col, sides[j]))

    # joint balls
    for j in range(J):
        c = cats[j]
        if c == "other":
            if known and has_torso:
                continue
            r = 0.045 * s
            add({j: 1}, {j: 1}, (r, r, r), (r, r, r), jcol)
            continue
        if c not in _JOINT_BALL:
            continue
        if c == "toe" and not ch[j]:
            continue  # toe tip is the foot capsule's end
        r = _JOINT_BALL[c] * s
        # ball joints in the colour of their limb, a little darker (a wooden mannequin's look)
        col = {"hand_end": skin, "ankle": shoes, "toe": shoes, "neck": skin,
               "wrist": skin, "elbow": skin}.get(c, jcol)
        if c == "knee":
            col = trousers * 1.25
        if c == "hip":
            col = trousers
        if c == "shoulder" and has_torso:
            col = shirt * 0.9
        if c in ("wrist", "elbow"):
            col = skin * 0.82
        add({j: 1}, {j: 1}, (r, r, r), (r, r, r), tint(col, sides[j]))

    # torso volume
    if has_torso:
        sh_half = 0.5 * np.linalg.norm(rest[lsho] - rest[rsho])
        hip_half = 0.5 * np.linalg.norm(rest[lhip] - rest[rhip])
        sh_half = float(np.clip(sh_half, 0.10 * s, 0.30 * s))
        hip_half = float(np.clip(hip_half, 0.06 * s, 0.22 * s))
        side_sh = {lsho: 1.0, rsho: -1.0}
        side_hp = {lhip: 1.0, rhip: -1.0}
        side_mid = {lsho: 1.0, rsho: -1.0, lhip: 1.0, rhip: -1.0}
        hm = {lhip: 0.5, rhip: 0.5}
        sm = {lsho: 0.5, rsho: 0.5}

        def lerp(u):  # point between hip centre (0) and shoulder centre (1)
            w: dict[int, float] = {}
            for k, x in hm.items():
                w[k] = w.get(k, 0.0) + x * (1 - u)
            for k, x in sm.items():
                w[k] = w.get(k, 0.0) + x * u
            return w

        # chest (shirt): from the waist to just below the shoulder line
        add(lerp(0.42), lerp(0.86),
            (hip_half + 0.05 * s, 0.08 * s, 0.095 * s),
            (sh_half * 0.93, 0.09 * s, 0.11 * s), shirt, sa=side_mid, sb=side_sh)
        # pelvis (trousers): from below the hip line to the waist
        add(lerp(-0.06), lerp(0.40),
            (hip_half + 0.045 * s, 0.06 * s, 0.095 * s),
            (hip_half + 0.04 * s, 0.05 * s, 0.09 * s), trousers, sa=side_hp, sb=side_mid)
        # shoulders: a short capsule across the shoulder line, rounding them off
        add({lsho: 0.92, rsho: 0.08}, {rsho: 0.92, lsho: 0.08},
            (0.06 * s, 0.06 * s, 0.065 * s), (0.06 * s, 0.06 * s, 0.065 * s), shirt)
        layout_extra["left_right"] = (lsho, rsho, lhip, rhip)

    # head
    head_r = 0.105 * s
    head_end = -1
    if head >= 0:
        for k in ch[head]:
            if cats[k] == "head_end":
                head_end = k
    head_inst = -1
    head_caps = -1
    if head >= 0 and head_end >= 0:
        head_caps = add({head: 0.62, head_end: 0.38}, {head: 0.38, head_end: 0.62},
                        (0.085 * s, 0.1 * s, 0.095 * s), (0.085 * s, 0.1 * s, 0.095 * s), skin,
                        sa=side_sh if has_torso else None, sb=side_sh if has_torso else None)
    else:
        if head < 0:
            # no names: the highest leaf carries the head
            cand = leaves if leaves else list(range(J))
            head = max(cand, key=lambda k: rest[k, 1])
        if neck < 0 and parents[head] >= 0:
            neck = int(parents[head])
        head_inst = add({head: 1}, {head: 1}, (0.085 * s, 0.1 * s, 0.095 * s),
                        (0.085 * s, 0.1 * s, 0.095 * s), skin,
                        sa=side_sh if has_torso else None, sb=side_sh if has_torso else None)
        head_caps = head_inst
    nose_inst = -1
    if has_torso:
        rn = 0.022 * s
        nose_inst = add({head: 1}, {head: 1}, (rn, rn, rn), (rn, rn, rn), skin)

    # feet: the joints of each foot (ankle + toe), else the lowest leaves
    feet: list[list[int]] = []
    for j in range(J):
        if cats[j] == "ankle":
            feet.append([j] + [k for k in ch[j] if cats[k] == "toe"])
    if not feet:
        low = sorted(leaves, key=lambda k: rest[k, 1])[:2]
        feet = [[k] for k in low if rest[k, 1] < np.median(rest[:, 1])]

    lay = BodyLayout(
        Wa=np.stack([r["Wa"] for r in rows]), Wb=np.stack([r["Wb"] for r in rows]),
        Sa=np.stack([r["Sa"] for r in rows]), Sb=np.stack([r["Sb"] for r in rows]),
        ra=np.stack([r["ra"] for r in rows]), rb=np.stack([r["rb"] for r in rows]),
        col=np.stack([r["col"] for r in rows]), scale=s, feet=feet[:4], head_joint=head,
        neck_joint=neck, head_inst=head_inst, nose_inst=nose_inst, head_radius=head_r,
        root=roots[0] if roots else 0, **layout_extra,
    )
    lay._head_capsule = head_caps
    return lay


# ---------------------------------------------------------------------------------------------
# geometry and matrices


def capsule_mesh(segments: int, rings: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit sphere split at the equator: vertices ``(n, 4)`` = (x, y, z, end), indices ``(m,)``.

    The lower hemisphere (end 0) and the upper (end 1) each have ``rings`` latitude bands; the
    equator ring is duplicated, one copy per end, and the band between them is the cylinder.
    Triangles wind counter-clockwise seen from outside.
    """
    lat_lo = np.linspace(-np.pi / 2, 0.0, rings + 1)
    lat_hi = np.linspace(0.0, np.pi / 2, rings + 1)
    lats = np.concatenate([lat_lo, lat_hi])
    ends = np.concatenate([np.zeros(rings + 1), np.ones(rings + 1)])
    lon = np.linspace(0.0, 2 * np.pi, segments + 1)
    LA, LO = np.meshgrid(lats, lon, indexing="ij")
    E = np.repeat(ends[:, None], segments + 1, axis=1)
    x = np.cos(LA) * np.cos(LO)
    z = -np.cos(LA) * np.sin(LO)
    y = np.sin(LA)
    verts = np.stack([x, y, z, E], axis=-1).reshape(-1, 4).astype(np.float32)
    nr, ns = len(lats), segments + 1
    i, k = np.meshgrid(np.arange(nr - 1), np.arange(segments), indexing="ij")
    v00 = i * ns + k
    v01 = i * ns + k + 1
    v10 = (i + 1) * ns + k
    v11 = (i + 1) * ns + k + 1
    tris = np.stack([np.stack([v00, v01, v11], -1), np.stack([v00, v11, v10], -1)], axis=2)
    # drop the degenerate triangles at the poles
    tris = tris.reshape(nr - 1, segments, 2, 3)
    keep = np.ones((nr - 1, segments, 2), dtype=bool)
    keep[0, :, 1] = True
    keep[0, :, 0] = False   # v00, v01 on the south pole coincide
    keep[-1, :, 1] = False  # v11, v10 on the north pole coincide
    idx = tris[keep].reshape(-1).astype(np.int32)
    return verts, idx


def perspective(fovy_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    f = 1.0 / math.tan(math.radians(fovy_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic(half_w: float, half_h: float, near: float, far: float) -> np.ndarray:
    m = np.eye(4)
    m[0, 0] = 1.0 / half_w
    m[1, 1] = 1.0 / half_h
    m[2, 2] = -2.0 / (far - near)
    m[2, 3] = -(far + near) / (far - near)
    return m


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    if np.linalg.norm(s) < 1e-9:
        s = np.cross(f, [0.0, 0.0, 1.0])
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def _set(prog, name: str, value) -> None:
    """Set a uniform if the compiled program kept it."""
    if name in prog:
        prog[name].value = value


def _gl(m: np.ndarray) -> bytes:
    return np.ascontiguousarray(m.T, dtype=np.float32).tobytes()


@dataclass
class Camera:
    """Orbit camera around a target that follows the dancer.

    ``azimuth`` (deg, 0 = looking along −Z from +Z, i.e. at the front of a dancer facing +Z;
    with ``relative_to_facing`` it is counted from the dancer's facing direction at the first
    frame of a clip, so the camera starts in front of the dancer whatever the skeleton's axes),
    ``elevation`` (deg above the horizon), ``distance`` (in body scales: 1 ≈ 1.75 m body),
    ``pan`` (m, added to the target in the camera's right/up axes), ``fov`` (vertical, deg).
    ``follow_tau`` (s) is the time constant of the exponential smoothing of the target.
    """

    azimuth: float = 18.0
    elevation: float = 9.0
    distance: float = 2.1
    fov: float = 36.0
    pan: np.ndarray = field(default_factory=lambda: np.zeros(2))
    follow: bool = True
    follow_tau: float = 0.6
    deadzone: float = 0.25
    relative_to_facing: bool = True   # azimuth counted from the dancer's facing at clip start
    target: np.ndarray | None = None
    goal: np.ndarray | None = None

    def reset(self) -> None:
        self.target = None
        self.goal = None

    def update(self, desired: np.ndarray, dt: float, scale: float = 1.0) -> np.ndarray:
        """Move the smoothed target towards ``desired`` over ``dt`` seconds; returns it.

        The camera re-aims only once the dancer is more than ``deadzone`` body scales from
        where it aims (horizontally), then glides there (time constant ``follow_tau``) and
        stops: dancing on the spot leaves the camera still.
        """
        desired = np.asarray(desired, dtype=np.float64)
        if self.target is None:
            self.target = desired.copy()
            self.goal = desired.copy()
        elif self.follow:
            off = desired - self.goal
            if math.hypot(off[0], off[2]) > self.deadzone * scale or abs(off[1]) > 0.5 * scale:
                self.goal = desired.copy()
            k = 1.0 - math.exp(-max(dt, 0.0) / max(self.follow_tau, 1e-6))
            step = (self.goal - self.target) * k
            if np.abs(self.goal - self.target).max() < 1e-4 * scale:
                self.target = self.goal.copy()
            else:
                self.target = self.target + step
        return self.target

    def eye_and_target(self, scale: float) -> tuple[np.ndarray, np.ndarray]:
        tgt = np.zeros(3) if self.target is None else self.target.copy()
        az, el = math.radians(self.azimuth), math.radians(self.elevation)
        back = np.array([math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])
        right = np.array([math.cos(az), 0.0, -math.sin(az)])
        up = np.cross(back, right)
        tgt = tgt + right * self.pan[0] + up * self.pan[1]
        d = self.distance * scale * 1.75
        return tgt + back * d, tgt


# ---------------------------------------------------------------------------------------------
# the renderer


def create_headless_context():
    """A standalone OpenGL 3.3+ context through EGL (falls back to the default backend).

    Raises :class:`LivedanceError` naming the missing system packages when neither works.
    """
    import moderngl

    errors = []
    for kw in ({"backend": "egl"}, {}):
        try:
            return moderngl.create_standalone_context(require=330, **kw)
        except Exception as exc:  # noqa: BLE001 - report every backend's reason
            errors.append(f"{kw.get('backend', 'default')}: {exc}")
    raise LivedanceError(
        "cannot create an OpenGL context for headless rendering ("
        + "; ".join(errors)
        + "); install the EGL/Mesa drivers, e.g. apt-get install libegl1 libgl1-mesa-dri"
    )


class AvatarRenderer:
    """Render a skeleton's poses as a shaded mannequin to RGB arrays (or a window's screen).

    Parameters
    ----------
    parents: ``(J,)`` parent index of every joint, −1 for the root.
    names: optional joint names (body-part recognition; see :func:`classify_joints`).
    size: ``(width, height)`` in pixels.
    rest: optional pose ``(J, 3)`` (m) to size the body from; default the first rendered pose.
    floor_y: height of the floor (m); ``None`` puts it under the lowest foot of the first pose.
    style, camera: :class:`AvatarStyle`, :class:`Camera`.
    ctx: an existing moderngl context (a window's); default a headless EGL context.
    scale: body scale (1 = a 1.75 m person) for the part radii and the camera distance;
        default estimated from the head-to-foot path through the skeleton in ``rest``.
    """

    def __init__(
        self,
        parents: Sequence[int] | np.ndarray,
        names: Sequence[str] | None = None,
        size: tuple[int, int] = (1280, 720),
        rest: np.ndarray | None = None,
        floor_y: float | None = 0.0,
        style: AvatarStyle | None = None,
        camera: Camera | None = None,
        ctx=None,
        scale: float | None = None,
    ):
        self.parents = np.asarray(parents, dtype=np.int64).reshape(-1)
        J = len(self.parents)
        if J == 0:
            raise LivedanceError("skeleton has no joints")
        if np.any(self.parents >= J) or np.any(self.parents < -1) or not np.any(self.parents < 0):
            raise LivedanceError("skeleton parents must be joint indices with -1 for the root")
        if np.any(self.parents >= np.arange(J)) and not self._is_tree(self.parents):
            raise LivedanceError("skeleton parents do not form a tree")
        if names is not None and len(names) != J:
            raise LivedanceError(f"skeleton has {J} joints but {len(names)} names")
        w, h = int(size[0]), int(size[1])
        if not (16 <= w <= 8192 and 16 <= h <= 8192):
            raise LivedanceError(f"render size {w}x{h} out of range (16..8192)")
        self.names = list(names) if names is not None else None
        self.size = (w, h)
        self.style = style or AvatarStyle()
        self.camera = camera or Camera()
        self.floor_y = floor_y
        self._scale = scale
        self.layout: BodyLayout | None = None
        self._foot_contact = np.zeros(4)
        self._prev_feet: np.ndarray | None = None
        self._overlays: dict = {}
        self._az_base: float | None = None
        if rest is not None:
            self._make_layout(self._check_pose(rest))

        self._own_ctx = ctx is None
        self.ctx = create_headless_context() if ctx is None else ctx
        with self.ctx:
            self._init_gl()

    @staticmethod
    def _is_tree(parents: np.ndarray) -> bool:
        for j in range(len(parents)):
            k, steps = j, 0
            while parents[k] >= 0:
                k = parents[k]
                steps += 1
                if steps > len(parents):
                    return False
        return True

    # -- setup -------------------------------------------------------------------------------

    def _init_gl(self) -> None:
        import moderngl

        ctx, st = self.ctx, self.style
        w, h = self.size
        if st.aa not in ("edge", "msaa", "ssaa", "none"):
            raise LivedanceError(f"unknown anti-aliasing mode {st.aa!r} (edge, msaa, ssaa, none)")
        self._samples = int(min(max(st.samples, 0), ctx.max_samples)) if st.aa == "msaa" else 0
        if st.aa == "ssaa":
            self._samples = 4
        elif self._samples < 2:
            self._samples = 0
        self._ssaa = st.aa == "ssaa"
        self._edge_aa = st.aa == "edge"
        self._objs: list = []

        def keep(o):
            self._objs.append(o)
            return o

        def prog(vs, fs):
            return keep(ctx.program(vertex_shader=vs, fragment_shader=fs))

        self.prog_mesh = prog(shaders.MESH_VS, shaders.MESH_FS)
        self.prog_depth = prog(shaders.MESH_VS, shaders.DEPTH_FS)
        self.prog_floor = prog(shaders.FLOOR_VS, shaders.FLOOR_FS)
        self.prog_shadow = prog(shaders.SHADOW_VS, shaders.SHADOW_FS)
        self.prog_decal = prog(shaders.DECAL_VS, shaders.DECAL_FS)
        self.prog_bg = prog(shaders.BG_VS, shaders.BG_FS)
        self.prog_ov = prog(shaders.OVERLAY_VS, shaders.OVERLAY_FS)

        # the figure: one instanced unit-sphere mesh, one draw call
        verts, idx = capsule_mesh(st.segments, st.rings)
        self.n_triangles_per_instance = len(idx) // 3
        vbo, ibo = keep(ctx.buffer(verts.tobytes())), keep(ctx.buffer(idx.tobytes()))
        self._inst = keep(ctx.buffer(reserve=256 * 21 * 4, dynamic=True))
        names_i = ["i_a", "i_b", "i_ra", "i_rb", "i_sa", "i_sb", "i_col"]
        self.vao_mesh = keep(ctx.vertex_array(
            self.prog_mesh,
            [(vbo, "3f 1f", "in_p", "in_e"), (self._inst, "3f 3f 3f 3f 3f 3f 3f/i", *names_i)],
            ibo))
        # the shadow mask is low-resolution: a coarser mesh is enough there
        sv, si = capsule_mesh(8, 3)
        svbo, sibo = keep(ctx.buffer(sv.tobytes())), keep(ctx.buffer(si.tobytes()))
        self.vao_depth = keep(ctx.vertex_array(
            self.prog_depth,
            [(svbo, "3f 1f", "in_p", "in_e"),
             (self._inst, "3f 3f 3f 3f 3f 3f 12x/i", *names_i[:6])], sibo))
        quad = keep(ctx.buffer(np.array([-1, -1, 1, -1, 1, 1, -1, -1, 1, 1, -1, 1],
                                        dtype=np.float32).tobytes()))
        uv = keep(ctx.buffer(np.array([0, 0, 1, 0, 1, 1, 0, 0, 1, 1, 0, 1],
                                      dtype=np.float32).tobytes()))
        self.vao_ov = keep(ctx.vertex_array(self.prog_ov, [(uv, "2f", "in_uv")]))
        self.vao_shadow = keep(ctx.vertex_array(self.prog_shadow, [(quad, "2f", "in_xz")]))
        self._decal_buf = keep(ctx.buffer(reserve=4 * 4 * 4, dynamic=True))
        self.vao_decal = keep(ctx.vertex_array(
            self.prog_decal, [(quad, "2f", "in_xz"), (self._decal_buf, "4f/i", "i_foot")]))
        # floor: a grid (fog and checker filter width are per vertex)
        g = np.linspace(-1.0, 1.0, 33, dtype=np.float32)
        gx, gz = np.meshgrid(g, g, indexing="xy")
        grid = keep(ctx.buffer(np.stack([gx, gz], -1).reshape(-1, 2).tobytes()))
        i, k = np.meshgrid(np.arange(32), np.arange(32), indexing="ij")
        v0 = i * 33 + k
        gidx = np.stack([v0, v0 + 33, v0 + 1, v0 + 1, v0 + 33, v0 + 34], -1).astype(np.int32)
        self.vao_floor = keep(ctx.vertex_array(self.prog_floor, [(grid, "2f", "in_xz")],
                                               keep(ctx.buffer(gidx.tobytes()))))
        # sky: a strip of 32 rows, colour per vertex
        yy = np.linspace(-1.0, 1.0, 33, dtype=np.float32)
        strip = np.stack([np.stack([-np.ones_like(yy), yy], -1),
                          np.stack([np.ones_like(yy), yy], -1)], 1).reshape(-1, 2)
        self._bg_n = len(strip)
        self.vao_bg = keep(ctx.vertex_array(self.prog_bg,
                                            [(keep(ctx.buffer(strip.tobytes())), "2f", "in_xy")]))

        # shadow: a low-resolution coverage mask of the body seen from the key light; bilinear
        # sampling gives the floor shadow its soft edge
        n = st.shadow_size
        self.mask_tex = keep(ctx.texture((n, n), 1))
        self.mask_tex.repeat_x = self.mask_tex.repeat_y = False
        self.mask_tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.shadow_fbo = keep(ctx.framebuffer(color_attachments=[self.mask_tex]))

        # cached floor + sky for the current camera
        self.bg_fbo = keep(ctx.framebuffer(color_attachments=[keep(ctx.renderbuffer((w, h), 4))]))
        self._bg_key = None
        # main off-screen target (no MSAA: floor and sky are smooth, the checker is filtered)
        self.main_fbo = keep(ctx.framebuffer(
            color_attachments=[keep(ctx.renderbuffer((w, h), 4))],
            depth_attachment=keep(ctx.depth_renderbuffer((w, h)))))
        # the figure is drawn with MSAA into a buffer the size of its bounding box, resolved and
        # blended over the scene (premultiplied alpha): anti-aliased silhouettes at a fraction
        # of full-screen MSAA's cost on a software rasteriser
        self._fig_cap = (0, 0)
        self._fig: tuple | None = None
        self._fig_objs: list = []
        self._frame = np.empty((h, w, 3), dtype=np.uint8)
        self._set_static_uniforms()

    def _figure_target(self, bw: int, bh: int):
        """Render fbo, resolve fbo and texture for a figure box of ``bw`` × ``bh`` pixels.

        MSAA: a multisampled fbo resolved into a texture of the box size.  SSAA: a texture of
        twice the box size in each direction, averaged 2x2 by one bilinear fetch per pixel when
        it is blended over the scene.
        """
        import moderngl

        cw, ch = self._fig_cap
        if bw > cw or bh > ch:
            for o in self._fig_objs:
                o.release()
            cw = min(self.size[0], max(cw, (bw + 63) // 64 * 64))
            ch = min(self.size[1], max(ch, (bh + 63) // 64 * 64))
            ctx = self.ctx
            if self._ssaa:
                tex = ctx.texture((2 * cw, 2 * ch), 4)
                tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
                db = ctx.depth_renderbuffer((2 * cw, 2 * ch))
                fb = ctx.framebuffer(color_attachments=[tex], depth_attachment=db)
                self._fig = (fb, fb, tex)
                self._fig_objs = [fb, db, tex]
            else:
                rb = ctx.renderbuffer((cw, ch), 4, samples=self._samples)
                db = ctx.depth_renderbuffer((cw, ch), samples=self._samples)
                ms = ctx.framebuffer(color_attachments=[rb], depth_attachment=db)
                tex = ctx.texture((cw, ch), 4)
                tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
                res = ctx.framebuffer(color_attachments=[tex])
                self._fig = (ms, res, tex)
                self._fig_objs = [ms, res, tex, rb, db]
            self._fig_cap = (cw, ch)
        return self._fig

    def _set_static_uniforms(self) -> None:
        st = self.style
        lin = _lin
        vals = {
            "u_key_col": lin((1.0, 0.95, 0.88)) * st.key,
            "u_fill_col": lin((0.75, 0.82, 1.0)) * st.fill,
            "u_rim_col": lin((1.0, 0.97, 0.92)) * st.rim,
            "u_sky": lin((0.70, 0.76, 0.88)) * st.ambient,
            "u_ground": lin((0.55, 0.50, 0.45)) * st.ambient * 0.6,
            "u_fog_col": np.asarray(st.bg_bottom, dtype=np.float64),
            "u_bg_top": np.asarray(st.bg_top, dtype=np.float64),
            "u_contact_col": np.asarray(st.contact, dtype=np.float64),
        }
        for prog in (self.prog_mesh, self.prog_floor, self.prog_bg, self.prog_decal):
            for k, v in vals.items():
                _set(prog, k, tuple(float(x) for x in v))
        _set(self.prog_floor, "u_tile", float(st.tile))
        _set(self.prog_shadow, "u_shadow_mask", 1)
        _set(self.prog_shadow, "u_texel", (1.0 / st.shadow_size, 1.0 / st.shadow_size))
        # the floor's lighting is constant: final colours of its squares, lit and shadowed
        sky = lin((0.70, 0.76, 0.88)) * st.ambient * 0.9
        key = lin((1.0, 0.95, 0.88)) * st.key * 0.80
        lit = []
        for name, base in (("a", st.floor_a), ("b", st.floor_b)):
            out = []
            for k in (1.0, 0.2):
                c = lin(base) * (sky + key * k)
                out.append(np.sqrt(np.clip(c / (1.0 + 0.2 * c), 0.0, 1.0)))
            _set(self.prog_floor, f"u_lit_{name}", tuple(float(x) for x in out[0]))
            lit.append(out[1].mean() / out[0].mean())
        _set(self.prog_shadow, "u_strength", float(1.0 - np.mean(lit)))

    def _make_layout(self, P: np.ndarray) -> None:
        self.layout = build_layout(self.parents, self.names, P, self.style, self._scale)
        if self.layout.n > 256:
            raise LivedanceError(f"skeleton too large to draw ({self.layout.n} primitives > 256)")
        if self.floor_y is None:
            feet = [j for f in self.layout.feet for j in f] or list(range(len(P)))
            self.floor_y = float(P[feet, 1].min() - 0.03 * self.layout.scale)

    def _check_pose(self, P) -> np.ndarray:
        P = np.asarray(P, dtype=np.float64)
        J = len(self.parents)
        if P.shape != (J, 3):
            raise LivedanceError(f"pose has shape {P.shape}, expected ({J}, 3) joint positions")
        if not np.all(np.isfinite(P)):
            raise LivedanceError("pose contains NaN or infinite joint positions")
        return P

    @property
    def scale(self) -> float:
        """Body scale (1 ≈ a 1.75 m person), known after the first pose."""
        return self.layout.scale if self.layout is not None else 1.0

    # -- per frame ---------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the camera's smoothed target and the contact state (start of a new clip)."""
        self.camera.reset()
        self._foot_contact[:] = 0.0
        self._prev_feet = None

    def _update_scene(self, P: np.ndarray, dt: float):
        lay = self.layout
        s = lay.scale
        # camera target: root over the floor, at ~55 % of the body height
        desired = np.array([P[lay.root, 0], self.floor_y + 0.93 * s, P[lay.root, 2]])
        if self.camera.target is None and self.camera.relative_to_facing:
            # first frame of a clip: orbit angle counted from where the dancer faces
            if self._az_base is None:
                self._az_base = self.camera.azimuth
            f = lay.facing(P)
            self.camera.azimuth = self._az_base + math.degrees(math.atan2(f[0], f[2]))
        self.camera.update(desired, dt, s)
        eye, tgt = self.camera.eye_and_target(s)
        w, h = self.size
        view = look_at(eye, tgt)
        dist = float(np.linalg.norm(eye - tgt))
        proj = perspective(self.camera.fov, w / h, max(0.05 * s, dist * 0.05), dist * 12 + 40 * s)
        vp = proj @ view
        # lights in the camera's yaw frame: key front-right-above, fill left, rim behind
        az = math.radians(self.camera.azimuth)
        yaw = np.array([[math.cos(az), 0, math.sin(az)], [0, 1, 0],
                        [-math.sin(az), 0, math.cos(az)]])

        def d(v):
            v = yaw @ np.asarray(v, dtype=np.float64)
            return v / np.linalg.norm(v)

        key, fill, rim = d((0.55, 1.05, 0.75)), d((-0.9, 0.35, 0.45)), d((-0.2, 0.7, -1.0))
        # shadow map: orthographic from the key light around the target
        c = np.array([tgt[0], self.floor_y + 0.9 * s, tgt[2]])
        ext = 1.7 * s
        lview = look_at(c + key * 4 * s, c, up=(0, 0, -1) if abs(key[1]) > 0.99 else (0, 1, 0))
        lvp = orthographic(ext, ext, 0.5 * s, 8.5 * s) @ lview
        # feet contact: low and slow
        feet = np.zeros((4, 4))
        if lay.feet:
            fp = np.array([P[f].mean(0) for f in lay.feet])
            low = np.array([P[f, 1].min() for f in lay.feet]) - self.floor_y
            if self._prev_feet is not None and self._prev_feet.shape == fp.shape and dt > 0:
                speed = np.linalg.norm(fp - self._prev_feet, axis=1) / dt
            else:
                speed = np.zeros(len(fp))
            self._prev_feet = fp
            on = (low < 0.07 * s) & (speed < 0.6 * s)
            k = 1.0 - math.exp(-max(dt, 1e-3) / 0.06) if dt > 0 else 1.0
            cur = self._foot_contact[: len(fp)]
            cur += (on.astype(float) - cur) * k
            near = np.clip(1.0 - low / (0.35 * s), 0.0, 1.0)
            feet[: len(fp), 0] = fp[:, 0]
            feet[: len(fp), 1] = fp[:, 2]
            feet[: len(fp), 2] = 0.11 * s * (0.6 + 0.4 * near) * (near > 0)
            feet[: len(fp), 3] = cur * near
        return vp, lvp, eye, tgt, (key, fill, rim), feet

    def draw(self, positions, caption: str | None = None, dt: float | None = None,
             fbo=None, flip: bool = True) -> None:
        """Draw one pose into ``fbo`` (default: the off-screen target; a window passes its screen).

        ``dt``: seconds since the previous pose (camera smoothing, contact speed); ``None``
        uses 1/60.  ``flip`` renders upside-down so that reading the pixels gives top-down rows.
        """
        P = self._check_pose(positions)
        with self.ctx:  # make this renderer's context current (several may exist)
            self._draw(P, caption, dt, fbo, flip)

    def _draw(self, P, caption, dt, fbo, flip) -> None:
        import moderngl

        if self.layout is None:
            self._make_layout(P)
        dt = 1.0 / 60.0 if dt is None else float(dt)
        vp, lvp, eye, tgt, (key, fill, rim), feet = self._update_scene(P, dt)
        self._last_vp = vp
        inst = self.layout.instances(P)
        self._inst.write(inst.tobytes())
        n = len(inst)
        ctx = self.ctx
        flipv = -1.0 if flip else 1.0
        s = self.layout.scale
        w, h = self.size
        fy = float(self.floor_y)

        # 1. coverage mask of the body seen from the key light
        self.shadow_fbo.use()
        self.shadow_fbo.clear(0.0, 0.0, 0.0, 0.0)
        ctx.enable_only(moderngl.NOTHING)
        self.prog_depth["u_vp"].write(_gl(lvp))
        self.prog_depth["u_flip"].value = 1.0
        self.vao_depth.render(moderngl.TRIANGLES, instances=n)

        # 2. the scene: floor, shadow and contact decals, sky (where nothing was drawn)
        target = fbo if fbo is not None else self.main_fbo
        target.use()
        ctx.viewport = (0, 0, w, h)
        # floor and sky depend on the camera only: re-drawn into a cached image when it moves
        key_bg = (tuple(np.round(eye, 7)), tuple(np.round(tgt, 7)), flip, fy)
        if key_bg != self._bg_key:
            self._draw_background(vp, eye, tgt, flipv, fy, s)
            self._bg_key = key_bg
        target.use()
        ctx.viewport = (0, 0, w, h)
        target.clear(depth=1.0)
        ctx.copy_framebuffer(target, self.bg_fbo)  # colour only: the depth stays cleared
        target.use()
        ctx.enable_only(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        # shadow rectangle: the body's footprint cast along the key light onto the floor
        cast = P - np.outer((P[:, 1] - fy) / max(key[1], 0.2), key)
        pts = np.vstack([P, cast])[:, [0, 2]]
        lo, hi = pts.min(0) - 0.3 * s, pts.max(0) + 0.3 * s
        self.mask_tex.use(location=1)
        ps = self.prog_shadow
        ps["u_vp"].write(_gl(vp))
        ps["u_light_vp"].write(_gl(lvp))
        ps["u_flip"].value = flipv
        ps["u_rect"].value = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        ps["u_floor_y"].value = fy
        self.vao_shadow.render(moderngl.TRIANGLES)
        nf = int(np.count_nonzero(feet[:, 2] > 0))
        if nf:
            self._decal_buf.write(np.ascontiguousarray(feet[feet[:, 2] > 0], np.float32).tobytes())
            pd = self.prog_decal
            pd["u_vp"].write(_gl(vp))
            pd["u_flip"].value = flipv
            pd["u_floor_y"].value = fy
            self.vao_decal.render(moderngl.TRIANGLES, instances=nf)
        ctx.enable_only(moderngl.DEPTH_TEST)

        # 3. the figure
        pm = self.prog_mesh
        for k, v in (("u_eye", tuple(float(x) for x in eye)), ("u_key_dir", tuple(key)),
                     ("u_fill_dir", tuple(fill)), ("u_rim_dir", tuple(rim)),
                     ("u_target", tuple(float(x) for x in tgt)), ("u_fog_near", 4.0 * s),
                     ("u_fog_far", 14.0 * s)):
            _set(pm, k, v)
        ctx.front_face = "cw" if flip else "ccw"
        box = self._figure_box(inst, vp) if self._samples else None
        _set(pm, "u_edge_aa", 1.0 if self._edge_aa else 0.0)
        if box is None:
            pm["u_vp"].write(_gl(vp))
            pm["u_flip"].value = flipv
            if self._edge_aa:
                # silhouettes blend over what is behind them: draw far to near
                c = 0.5 * (inst[:, 0:3] + inst[:, 3:6])
                order = np.argsort(-np.linalg.norm(c - eye, axis=1), kind="stable")
                self._inst.write(inst[order].tobytes())
                ctx.enable_only(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
                ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
            else:
                ctx.enable_only(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
            self.vao_mesh.render(moderngl.TRIANGLES, instances=n)
        elif box[2] > box[0] and box[3] > box[1]:
            x0, y0, x1, y1 = box
            bw, bh = x1 - x0, y1 - y0
            ms, res, tex = self._figure_target(bw, bh)
            cw, ch = self._fig_cap
            k = 2 if self._ssaa else 1
            # clip-space map of the box (unflipped pixel rows, bottom-up) onto the small
            # target; the shader's flip comes after it, so the small image is flipped like
            # the main one
            sx, sy = w / bw, h / bh
            cx, cy = (x0 + x1) / w - 1.0, (y0 + y1) / h - 1.0
            T = np.array([[sx, 0, 0, -sx * cx], [0, sy, 0, -sy * cy], [0, 0, 1, 0],
                          [0, 0, 0, 1.0]])
            ms.use()
            ctx.viewport = (0, 0, k * bw, k * bh)
            ms.clear(0.0, 0.0, 0.0, 0.0, depth=1.0, viewport=(0, 0, k * bw, k * bh))
            pm["u_vp"].write(_gl(T @ vp))
            pm["u_flip"].value = flipv
            ctx.enable_only(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
            self.vao_mesh.render(moderngl.TRIANGLES, instances=n)
            if res is not ms:
                ctx.copy_framebuffer(res, ms)
            target.use()
            ctx.viewport = (0, 0, w, h)
            ctx.enable_only(moderngl.BLEND)
            ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
            tex.use(location=3)
            po = self.prog_ov
            po["u_tex"].value = 3
            po["u_vflip"].value = 1.0 if flip else 0.0
            po["u_uvscale"].value = (bw / cw, bh / ch)
            po["u_rect"].value = (2 * x0 / w - 1, 2 * y0 / h - 1, 2 * x1 / w - 1, 2 * y1 / h - 1)
            po["u_flip"].value = flipv
            self.vao_ov.render(moderngl.TRIANGLES)
        ctx.enable_only(moderngl.NOTHING)

        # 4. caption
        if caption:
            self._draw_overlay(caption, flipv)

    def _draw_background(self, vp, eye, tgt, flipv, fy, s) -> None:
        """Sky (above the horizon only) and floor into :attr:`bg_fbo`."""
        import moderngl

        ctx = self.ctx
        w, h = self.size
        self.bg_fbo.use()
        ctx.viewport = (0, 0, w, h)
        fog = self.style.bg_bottom
        self.bg_fbo.clear(fog[0], fog[1], fog[2], 1.0)
        # a software rasteriser pays for every covered pixel: no overdraw between sky and floor
        fwd = tgt - eye
        fwd_h = np.array([fwd[0], 0.0, fwd[2]])
        fwd_h /= max(np.linalg.norm(fwd_h), 1e-9)
        hz = vp @ np.r_[eye + fwd_h * 30.0 * s, 1.0]
        ylo = float(np.clip(hz[1] / hz[3] - 0.02, -1.0, 1.0)) if hz[3] > 0 else -1.0
        ctx.enable_only(moderngl.NOTHING)
        pb = self.prog_bg
        pb["u_flip"].value = flipv
        pb["u_eye"].value = tuple(float(x) for x in eye)
        pb["u_inv_vp"].write(_gl(np.linalg.inv(vp)))
        _set(pb, "u_ylo", ylo)
        if ylo < 1.0:
            self.vao_bg.render(moderngl.TRIANGLE_STRIP, vertices=self._bg_n)
        pf = self.prog_floor
        pf["u_vp"].write(_gl(vp))
        pix = 2.0 * math.tan(math.radians(self.camera.fov) / 2) / h
        for k, v in (("u_flip", flipv), ("u_center", (float(tgt[0]), fy, float(tgt[2]))),
                     ("u_eye", tuple(float(x) for x in eye)), ("u_half", 20.0 * s),
                     ("u_fog_near", 4.0 * s), ("u_fog_far", 14.0 * s), ("u_pix", pix)):
            _set(pf, k, v)
        self.vao_floor.render(moderngl.TRIANGLES)

    def _figure_box(self, inst: np.ndarray, vp: np.ndarray) -> tuple[int, int, int, int] | None:
        """Pixel box ``(x0, y0, x1, y1)`` (GL rows, bottom-up, clipped) around the figure, or
        ``None`` when part of it is behind the camera (then it is drawn without the box)."""
        pts = np.vstack([inst[:, 0:3], inst[:, 3:6]]).astype(np.float64)
        rad = np.concatenate([inst[:, 6:12].max(1), inst[:, 6:12].max(1)])
        X = np.c_[pts, np.ones(len(pts))] @ vp.T
        if np.any(X[:, 3] <= 1e-3):
            return None
        w, h = self.size
        ndc = X[:, :2] / X[:, 3:4]
        f = h / (2.0 * math.tan(math.radians(self.camera.fov) / 2))
        r_px = rad * f / X[:, 3] + 3.0
        px = (ndc[:, 0] + 1) * 0.5 * w
        py = (ndc[:, 1] + 1) * 0.5 * h
        x0 = int(max(0, math.floor((px - r_px).min())))
        x1 = int(min(w, math.ceil((px + r_px).max())))
        y0 = int(max(0, math.floor((py - r_px).min())))
        y1 = int(min(h, math.ceil((py + r_px).max())))
        return x0, y0, max(x0, x1), max(y0, y1)

    def _draw_overlay(self, text: str, flipv: float, corner: str = "tl") -> None:
        """Blend ``text`` in a corner (``'tl'`` or ``'tr'``); textures are cached per corner."""
        import moderngl

        cached = self._overlays.get(corner)
        if cached is None or cached[0] != text:
            img = _text_image(text, max(14, self.size[1] // 28))
            if cached is not None:
                cached[1].release()
            th, tw = img.shape[:2]
            tex = self.ctx.texture((tw, th), 4, img.tobytes())
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            cached = (text, tex, (tw, th))
            self._overlays[corner] = cached
        _, tex, (tw, th) = cached
        w, h = self.size
        m = max(8, h // 60)
        x0 = -1 + 2 * m / w if corner == "tl" else 1 - 2 * (m + tw) / w
        y1 = 1 - 2 * m / h
        rect = (x0, y1 - 2 * th / h, x0 + 2 * tw / w, y1)
        self.ctx.enable_only(moderngl.BLEND)
        self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        tex.use(location=1)
        self.prog_ov["u_tex"].value = 1
        self.prog_ov["u_rect"].value = rect
        self.prog_ov["u_flip"].value = flipv
        self.prog_ov["u_vflip"].value = 1.0
        self.prog_ov["u_uvscale"].value = (1.0, 1.0)
        self.vao_ov.render(moderngl.TRIANGLES)
        self.ctx.disable(moderngl.BLEND)

    def render(self, positions, caption: str | None = None, dt: float | None = None
               ) -> np.ndarray:
        """Render one pose ``(J, 3)`` (m, Y up) → RGB ``(H, W, 3)`` uint8, rows top-down.

        The returned array is reused by the next call: copy it to keep it.
        """
        self.draw(positions, caption, dt)
        with self.ctx:
            self.main_fbo.read_into(self._frame, components=3, alignment=1)
        return self._frame

    def render_sequence(self, poses: Iterable[np.ndarray], fps: float = 60.0,
                        captions: Iterable[str | None] | Callable[[int], str | None] | None = None,
                        copy: bool = False) -> Iterator[np.ndarray]:
        """Yield an RGB frame per pose at ``fps`` (camera smoothing uses dt = 1/fps).

        ``captions``: an iterable aligned with ``poses`` or a function of the frame index.
        Frames are the renderer's reused buffer unless ``copy`` (the video writer copies).
        """
        if fps <= 0:
            raise LivedanceError(f"fps must be positive, got {fps}")
        self.reset()
        cap_it = iter(captions) if captions is not None and not callable(captions) else None
        for i, P in enumerate(poses):
            if callable(captions):
                cap = captions(i)
            elif cap_it is not None:
                cap = next(cap_it, None)
            else:
                cap = None
            fr = self.render(P, cap, dt=1.0 / fps)
            yield fr.copy() if copy else fr

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(n, 2)`` (x right, y down) of world points ``(n, 3)`` in the
        last rendered frame's camera (for tests and overlays)."""
        if self.layout is None:
            raise LivedanceError("project() needs a rendered pose first")
        eye, tgt = self.camera.eye_and_target(self.layout.scale)
        w, h = self.size
        dist = float(np.linalg.norm(eye - tgt))
        s = self.layout.scale
        proj = perspective(self.camera.fov, w / h, max(0.05 * s, dist * 0.05), dist * 12 + 40 * s)
        X = np.c_[np.asarray(points, float), np.ones(len(points))] @ (proj @ look_at(eye, tgt)).T
        ndc = X[:, :2] / X[:, 3:4]
        return np.c_[(ndc[:, 0] + 1) * 0.5 * w, (1 - ndc[:, 1]) * 0.5 * h]

    def save_png(self, path: str | os.PathLike, frame: np.ndarray | None = None,
                 force: bool = False) -> Path:
        """Write ``frame`` (default: the last rendered one) as a PNG, atomically."""
        import cv2

        p = check_output_path(path, force=force)
        img = self._frame if frame is None else frame
        with atomic_output(p) as tmp:
            if not cv2.imwrite(str(tmp), np.ascontiguousarray(img[:, :, ::-1])):
                raise LivedanceError(f"{p}: could not write PNG")
        return p

    def release(self) -> None:
        """Free the GL objects (and the context if the renderer made it)."""
        with self.ctx:
            self._release()
        if self._own_ctx:
            self.ctx.release()

    def _release(self) -> None:
        for obj in reversed(self._objs):
            obj.release()
        self._objs = []
        for o in self._fig_objs:
            o.release()
        self._fig_objs, self._fig, self._fig_cap = [], None, (0, 0)
        for _, tex, _ in self._overlays.values():
            tex.release()
        self._overlays = {}

    def __enter__(self) -> AvatarRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _text_image(text: str, px: int) -> np.ndarray:
    """RGBA ``(h, w, 4)`` uint8 image of ``text`` (white with a dark outline, clear elsewhere)."""
    import cv2

    font = cv2.FONT_HERSHEY_DUPLEX
    sc = px / 22.0
    th = max(1, int(round(sc * 1.3)))
    lines = text.split("\n")
    sizes = [cv2.getTextSize(ln, font, sc, th + 2)[0] for ln in lines]
    lh = int(px * 1.45)
    W = max(sz[0] for sz in sizes) + 2 * int(px * 0.5)
    H = lh * len(lines) + int(px * 0.5)
    img = np.zeros((H, W, 4), dtype=np.uint8)
    img[..., 3] = 0
    pad = int(px * 0.5)
    # translucent panel
    img[:, :, :3] = 20
    img[:, :, 3] = 120
    for k, ln in enumerate(lines):
        org = (pad, pad // 2 + lh * k + px)
        cv2.putText(img, ln, org, font, sc, (255, 255, 255, 255), th, cv2.LINE_AA)
    return img


# ---------------------------------------------------------------------------------------------
# window mode


class AvatarWindow:
    """An interactive pygame/OpenGL window showing the mannequin.

    Mouse: left-drag orbit, right- or middle-drag (or shift+left) pan, wheel zoom.
    Keys: arrows orbit, +/- zoom, W/A/S/D pan, F toggles following, R resets the view,
    C or F12 writes ``capture-NNNN.png`` into ``capture_dir``, Space pauses, Esc/Q quits.
    An fps counter is shown in the top-right corner and in the window title.
    """

    def __init__(self, parents, names=None, size=(1280, 720), title="livedance",
                 capture_dir: str | os.PathLike = ".", vsync: bool = False, **kw):
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import moderngl
        import pygame

        self.pg = pygame
        try:
            pygame.display.init()
            pygame.display.gl_set_attribute(pygame.GL_CONTEXT_MAJOR_VERSION, 3)
            pygame.display.gl_set_attribute(pygame.GL_CONTEXT_MINOR_VERSION, 3)
            pygame.display.gl_set_attribute(pygame.GL_CONTEXT_PROFILE_MASK,
                                            pygame.GL_CONTEXT_PROFILE_CORE)
            pygame.display.gl_set_attribute(pygame.GL_DEPTH_SIZE, 24)
            flags = pygame.OPENGL | pygame.DOUBLEBUF
            pygame.display.set_mode(size, flags, vsync=1 if vsync else 0)
            ctx = moderngl.create_context()
        except Exception as exc:  # noqa: BLE001 - one line for the user
            raise LivedanceError(f"cannot open an OpenGL window ({exc}); is a display available "
                                 "(DISPLAY / xvfb-run)?") from exc
        pygame.display.set_caption(title)
        self.title = title
        self.renderer = AvatarRenderer(parents, names, size=size, ctx=ctx, **kw)
        self.ctx = ctx
        self.capture_dir = Path(capture_dir)
        self.paused = False
        self.running = True
        self.fps = 0.0
        self._times: list[float] = []
        self._n_capt = 0
        self._drag: int | None = None
        self._fps_text = ""
        self._fps_shown_at = 0.0
        self.captured: list[Path] = []
        self.shown = 0

    # -- drawing -----------------------------------------------------------------------------

    def show(self, positions, caption: str | None = None, dt: float | None = None) -> None:
        """Draw one pose off-screen, add the fps counter, copy it to the window and flip."""
        r = self.renderer
        r.draw(positions, caption, dt=dt, flip=False)
        now = time.perf_counter()
        self._times.append(now)
        self._times = [t for t in self._times if now - t < 1.0]
        if len(self._times) > 1:
            self.fps = (len(self._times) - 1) / (self._times[-1] - self._times[0])
        if now - self._fps_shown_at > 0.25:
            self._fps_text = f"{self.fps:4.0f} fps"
            self._fps_shown_at = now
        r.main_fbo.use()
        r._draw_overlay(self._fps_text, 1.0, corner="tr")
        self.ctx.copy_framebuffer(self.ctx.screen, r.main_fbo)
        self.pg.display.flip()
        self.shown += 1

    def capture(self, path: str | os.PathLike | None = None) -> Path:
        """Write the window's last image (with its fps counter) as a PNG; returns its path."""
        import cv2

        w, h = self.renderer.size
        buf = self.renderer.main_fbo.read(components=3, alignment=1)
        img = np.frombuffer(buf, dtype=np.uint8).reshape(h, w, 3)[::-1]
        if path is None:
            while True:
                path = self.capture_dir / f"capture-{self._n_capt:04d}.png"
                self._n_capt += 1
                if not Path(path).exists():
                    break
        p = check_output_path(path)
        with atomic_output(p) as tmp:
            if not cv2.imwrite(str(tmp), np.ascontiguousarray(img[:, :, ::-1])):
                raise LivedanceError(f"{p}: could not write PNG")
        self.captured.append(p)
        return p

    # -- input -------------------------------------------------------------------------------

    def poll(self) -> bool:
        """Handle pending input events; returns False once the user asked to quit."""
        pg = self.pg
        cam = self.renderer.camera
        s = self.renderer.scale * 1.75
        for ev in pg.event.get():
            if ev.type == pg.QUIT:
                self.running = False
            elif ev.type == pg.KEYDOWN:
                k = ev.key
                if k in (pg.K_ESCAPE, pg.K_q):
                    self.running = False
                elif k in (pg.K_c, pg.K_F12):
                    self.capture()
                elif k == pg.K_SPACE:
                    self.paused = not self.paused
                elif k == pg.K_f:
                    cam.follow = not cam.follow
                elif k == pg.K_r:
                    cam.azimuth, cam.elevation, cam.distance = 18.0, 9.0, 2.1
                    cam.pan = np.zeros(2)
                    cam.follow = True
                elif k == pg.K_LEFT:
                    cam.azimuth -= 10
                elif k == pg.K_RIGHT:
                    cam.azimuth += 10
                elif k == pg.K_UP:
                    cam.elevation = min(85.0, cam.elevation + 5)
                elif k == pg.K_DOWN:
                    cam.elevation = max(-10.0, cam.elevation - 5)
                elif k in (pg.K_PLUS, pg.K_EQUALS, pg.K_KP_PLUS):
                    cam.distance = max(0.4, cam.distance / 1.1)
                elif k in (pg.K_MINUS, pg.K_KP_MINUS):
                    cam.distance = min(20.0, cam.distance * 1.1)
                elif k == pg.K_a:
                    cam.pan = cam.pan + [-0.05 * s, 0]
                elif k == pg.K_d:
                    cam.pan = cam.pan + [0.05 * s, 0]
                elif k == pg.K_w:
                    cam.pan = cam.pan + [0, 0.05 * s]
                elif k == pg.K_s:
                    cam.pan = cam.pan + [0, -0.05 * s]
            elif ev.type == pg.MOUSEBUTTONDOWN and ev.button in (1, 2, 3):
                shift = pg.key.get_mods() & pg.KMOD_SHIFT
                self._drag = 3 if (ev.button in (2, 3) or shift) else 1
            elif ev.type == pg.MOUSEBUTTONUP:
                self._drag = None
            elif ev.type == pg.MOUSEMOTION and self._drag is not None:
                dx, dy = ev.rel
                if self._drag == 1:
                    cam.azimuth -= dx * 0.4
                    cam.elevation = float(np.clip(cam.elevation + dy * 0.3, -10, 85))
                else:
                    k = cam.distance * s / self.renderer.size[1]
                    cam.pan = cam.pan + [-dx * k, dy * k]
            elif ev.type == pg.MOUSEWHEEL:
                cam.distance = float(np.clip(cam.distance * (0.9 ** ev.y), 0.4, 20.0))
        return self.running

    def run(self, poses, fps: float = 60.0, captions=None, loop: bool = True,
            max_frames: int | None = None) -> None:
        """Play ``poses`` (``(T, J, 3)`` array, or a function ``t_seconds -> (J, 3)``) in real
        time until the user quits (or ``max_frames`` frames have been shown).

        ``captions``: list aligned with the frames or a function of the frame index.
        """
        pg = self.pg
        arr = None if callable(poses) else np.asarray(poses, dtype=np.float64)
        if arr is not None and (arr.ndim != 3 or len(arr) == 0):
            raise LivedanceError(f"poses must be (T, J, 3), got shape {arr.shape}")
        t0 = time.perf_counter()
        t_play = 0.0
        last = t0
        shown = 0
        while self.poll():
            now = time.perf_counter()
            if not self.paused:
                t_play += now - last
            dt = now - last
            last = now
            i = int(t_play * fps)
            if arr is not None:
                if i >= len(arr):
                    if not loop:
                        break
                    i %= len(arr)
                P = arr[i]
            else:
                P = poses(t_play)
            cap = captions(i) if callable(captions) else (
                captions[i] if captions is not None and i < len(captions) else None)
            self.show(P, cap, dt=dt)
            pg.display.set_caption(f"{self.title} — {self.fps:.0f} fps")
            shown += 1
            if max_frames is not None and shown >= max_frames:
                break

    def close(self) -> None:
        self.renderer.release()
        self.pg.display.quit()

    def __enter__(self) -> AvatarWindow:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
