"""The mannequin's body: which joint is which body part, and the primitives made from them.

The skeleton is generic: ``parents`` (``(n_joints,)`` ints, −1 for the root) and, per frame,
joint world positions ``(n_joints, 3)`` in metres with Y up.  Optional joint ``names`` let the
renderer recognise body parts (head, neck, spine, shoulders, elbows, wrists, hands, hips, knees,
ankles, toes; BVH/CMU, Plug-in-Gait and ``l_knee``-style names are understood,
:func:`classify_joints`) and give them sensible radii, a torso volume, a head with a nose
showing where the dancer faces, and feet with a floor-contact cue.  Without names every bone is
a capsule of the same radius and the highest leaf gets a head.

Every primitive is a tapered capsule with an elliptical cross-section whose ends, side hints
and radii are linear maps of the joint positions (:class:`BodyLayout`, made once per skeleton
by :func:`build_layout`), so a frame's ``(n_instances, 21)`` instance data is a few matrix
products.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from livedance.errors import LivedanceError

__all__ = ["CATEGORIES", "AvatarStyle", "BodyLayout", "build_layout", "classify_joints",
           "linear_rgb"]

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


def linear_rgb(c: Sequence[float]) -> np.ndarray:
    """sRGB-ish colour ``(3,)`` (0..1) → linear RGB ``(3,)`` (the shaders encode with gamma
    2.0)."""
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
    """Make the :class:`BodyLayout` of a skeleton from one pose (its sizes).

    Parameters
    ----------
    parents : ndarray, shape (J,), int
        Parent of every joint, −1 for the root.
    names : sequence of J str, or None
        Joint names (body-part recognition, :func:`classify_joints`).
    rest : ndarray, shape (J, 3), metres
        A pose to size the body from.
    style : AvatarStyle
        Colours.
    scale : float, optional
        Body scale (1 = a 1.75 m person); default from the head-to-foot path through the
        tree in ``rest``.

    Returns
    -------
    BodyLayout
        Primitives in drawing order: bones, joint balls, the torso volume, the head, the nose.
    """
    return _LayoutBuilder(parents, names, rest, style, scale).build()


def body_scale(parents: np.ndarray, rest: np.ndarray) -> float:
    """Body scale (1 = a 1.75 m person) of pose ``rest`` ``(J, 3)``: the head-to-foot path
    through the tree (1.62 m for a 1.75 m body), clipped to [0.05, 10]; a larger skeleton is
    refused (its positions are not in metres)."""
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
    return float(np.clip(scale, 0.05, 10.0))


#: body part of the bone below a joint of these categories
_LIMB = {"shoulder": "arm", "elbow": "arm", "wrist": "arm", "hip": "leg", "knee": "leg",
         "ankle": "leg"}
#: joints covered by the torso volume (when the skeleton has shoulders and hips)
_TORSO_CATS = {"pelvis", "spine", "clavicle"}


class _LayoutBuilder:
    """The primitives of one skeleton's mannequin, added part by part (:func:`build_layout`).

    Every primitive is a row of linear maps of the joint positions (:meth:`add`); the rows are
    added in drawing order: bones, joint balls, torso, head, nose.
    """

    def __init__(self, parents, names, rest, style, scale):
        J = len(parents)
        self.parents, self.rest, self.style, self.J = parents, rest, style, J
        self.ch = _children(parents)
        self.leaves = [j for j in range(J) if not self.ch[j]]
        self.roots = [j for j in range(J) if parents[j] < 0]
        if names is not None:
            cats, sides = classify_joints(names, parents)
        else:
            cats, sides = ["other"] * J, np.zeros(J, dtype=np.int64)
        self.known = sum(c != "other" for c in cats) >= max(4, J // 3)
        if not self.known:
            cats = ["other"] * J
        self.cats, self.sides = cats, sides
        self.s = body_scale(parents, rest) if scale is None else scale
        self.skin, self.shirt = linear_rgb(style.skin), linear_rgb(style.shirt)
        self.trousers = linear_rgb(style.trousers)
        self.jcol, self.shoes = linear_rgb(style.joints), linear_rgb(style.shoes)
        self.rows: list[dict] = []
        self.lsho, self.rsho = self.find("shoulder", 1), self.find("shoulder", -1)
        self.lhip, self.rhip = self.find("hip", 1), self.find("hip", -1)
        self.neck, self.head = self.find("neck"), self.find("head")
        self.has_torso = min(self.lsho, self.rsho, self.lhip, self.rhip) >= 0
        self.extra: dict = {}

    # -- helpers ---------------------------------------------------------------------------
    def add(self, wa, wb, ra, rb, col, sa=None, sb=None) -> int:
        """Add a primitive: end points ``wa``, ``wb`` and side hints ``sa``, ``sb`` as
        ``{joint: weight}``, radii ``(3,)`` (m) at either end, linear colour ``(3,)``; returns
        its instance index."""
        J = self.J

        def vec(w):
            v = np.zeros(J)
            if w is not None:
                for k, x in w.items():
                    v[k] += x
            return v

        self.rows.append(dict(Wa=vec(wa), Wb=vec(wb), Sa=vec(sa), Sb=vec(sb),
                              ra=np.asarray(ra, float), rb=np.asarray(rb, float),
                              col=np.asarray(col, float)))
        return len(self.rows) - 1

    def tint(self, col, side):
        """``col`` lightened by ``style.left_tint`` on the dancer's left (side +1)."""
        if side > 0 and self.style.left_tint > 0:
            return col + (1.0 - col) * self.style.left_tint
        return col

    def find(self, cat, side=None) -> int:
        """The first joint of category ``cat`` (and ``side``), −1 if none."""
        for j in range(self.J):
            if self.cats[j] == cat and (side is None or self.sides[j] == side):
                return j
        return -1

    # -- parts -----------------------------------------------------------------------------
    def build(self) -> BodyLayout:
        self.bones()
        self.joint_balls()
        if self.has_torso:
            self.torso()
        head_caps, head_inst = self.head_primitives()
        nose_inst = -1
        if self.has_torso:
            rn = 0.022 * self.s
            nose_inst = self.add({self.head: 1}, {self.head: 1}, (rn, rn, rn), (rn, rn, rn),
                                 self.skin)
        rows = self.rows
        lay = BodyLayout(
            Wa=np.stack([r["Wa"] for r in rows]), Wb=np.stack([r["Wb"] for r in rows]),
            Sa=np.stack([r["Sa"] for r in rows]), Sb=np.stack([r["Sb"] for r in rows]),
            ra=np.stack([r["ra"] for r in rows]), rb=np.stack([r["rb"] for r in rows]),
            col=np.stack([r["col"] for r in rows]), scale=self.s, feet=self.feet()[:4],
            head_joint=self.head, neck_joint=self.neck, head_inst=head_inst,
            nose_inst=nose_inst, head_radius=0.105 * self.s,
            root=self.roots[0] if self.roots else 0, **self.extra,
        )
        lay._head_capsule = head_caps
        return lay

    def bones(self) -> None:
        """A capsule per bone (those inside the torso volume and the head left out)."""
        cats, sides, s = self.cats, self.sides, self.s
        skin, shirt, trousers, shoes = self.skin, self.shirt, self.trousers, self.shoes
        lhip, rhip, has_torso = self.lhip, self.rhip, self.has_torso
        for j in range(self.J):
            p = self.parents[j]
            if p < 0:
                continue
            pc, cc = cats[p], cats[j]
            if pc == "other" or cc == "other":
                if self.known and (pc in _TORSO_CATS or cc in _TORSO_CATS) and has_torso:
                    continue
                r = 0.035 * s
                self.add({p: 1}, {j: 1}, (r, r, r), (r, r, r), skin)
                continue
            if pc in _TORSO_CATS and has_torso and cc not in ("neck",):
                continue  # covered by the torso volume
            if pc == "head":
                continue
            if pc in _TORSO_CATS and cc == "neck" and has_torso:
                r0 = 0.045 * s
                self.add({p: 0.3, j: 0.7}, {j: 1}, (r0, r0, r0), (r0, r0, r0), skin)
                continue
            r0, r1 = _BONE_RADII.get(pc, (0.04, 0.035))
            r0, r1 = r0 * s, r1 * s
            kind = _LIMB.get(pc)
            col = skin
            if kind == "leg":
                col = trousers if pc in ("hip", "knee") else shoes
            if pc == "ankle":
                # foot: flattened, wider across
                self.add({p: 1}, {j: 1}, (r0 * 1.15, r0, r0 * 0.8), (r1 * 1.2, r1, r1 * 0.75),
                         self.tint(shoes, sides[j]),
                         sa={lhip: 1, rhip: -1} if lhip >= 0 <= rhip else None,
                         sb={lhip: 1, rhip: -1} if lhip >= 0 <= rhip else None)
                continue
            if pc == "shoulder" and has_torso:
                col = shirt  # short sleeve: upper arm in shirt colour
            self.add({p: 1}, {j: 1}, (r0, r0, r0), (r1, r1, r1), self.tint(col, sides[j]))

    def joint_balls(self) -> None:
        """A ball at every recognised joint (every joint without names)."""
        cats, s = self.cats, self.s
        skin, shirt, trousers, shoes = self.skin, self.shirt, self.trousers, self.shoes
        for j in range(self.J):
            c = cats[j]
            if c == "other":
                if self.known and self.has_torso:
                    continue
                r = 0.045 * s
                self.add({j: 1}, {j: 1}, (r, r, r), (r, r, r), self.jcol)
                continue
            if c not in _JOINT_BALL:
                continue
            if c == "toe" and not self.ch[j]:
                continue  # toe tip is the foot capsule's end
            r = _JOINT_BALL[c] * s
            # ball joints in the colour of their limb, a little darker (a wooden mannequin's
            # look)
            col = {"hand_end": skin, "ankle": shoes, "toe": shoes, "neck": skin,
                   "wrist": skin, "elbow": skin}.get(c, self.jcol)
            if c == "knee":
                col = trousers * 1.25
            if c == "hip":
                col = trousers
            if c == "shoulder" and self.has_torso:
                col = shirt * 0.9
            if c in ("wrist", "elbow"):
                col = skin * 0.82
            self.add({j: 1}, {j: 1}, (r, r, r), (r, r, r), self.tint(col, self.sides[j]))

    def torso(self) -> None:
        """The torso volume: chest, pelvis and a capsule across the shoulders."""
        rest, s, shirt, trousers = self.rest, self.s, self.shirt, self.trousers
        lsho, rsho, lhip, rhip = self.lsho, self.rsho, self.lhip, self.rhip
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
        self.add(lerp(0.42), lerp(0.86),
                 (hip_half + 0.05 * s, 0.08 * s, 0.095 * s),
                 (sh_half * 0.93, 0.09 * s, 0.11 * s), shirt, sa=side_mid, sb=side_sh)
        # pelvis (trousers): from below the hip line to the waist
        self.add(lerp(-0.06), lerp(0.40),
                 (hip_half + 0.045 * s, 0.06 * s, 0.095 * s),
                 (hip_half + 0.04 * s, 0.05 * s, 0.09 * s), trousers, sa=side_hp, sb=side_mid)
        # shoulders: a short capsule across the shoulder line, rounding them off
        self.add({lsho: 0.92, rsho: 0.08}, {rsho: 0.92, lsho: 0.08},
                 (0.06 * s, 0.06 * s, 0.065 * s), (0.06 * s, 0.06 * s, 0.065 * s), shirt)
        self.extra["left_right"] = (lsho, rsho, lhip, rhip)

    def head_primitives(self) -> tuple[int, int]:
        """The head: a capsule between the head joint and its end joint, else an instance
        placed above the head joint per frame (the highest leaf's without names).  Returns
        ``(head capsule, head instance placed per frame or -1)``; may settle ``head`` and
        ``neck``."""
        s, skin, cats = self.s, self.skin, self.cats
        side_sh = {self.lsho: 1.0, self.rsho: -1.0} if self.has_torso else None
        head, head_end = self.head, -1
        if head >= 0:
            for k in self.ch[head]:
                if cats[k] == "head_end":
                    head_end = k
        head_inst = -1
        if head >= 0 and head_end >= 0:
            head_caps = self.add({head: 0.62, head_end: 0.38}, {head: 0.38, head_end: 0.62},
                                 (0.085 * s, 0.1 * s, 0.095 * s),
                                 (0.085 * s, 0.1 * s, 0.095 * s), skin, sa=side_sh, sb=side_sh)
        else:
            if head < 0:
                # no names: the highest leaf carries the head
                cand = self.leaves if self.leaves else list(range(self.J))
                head = max(cand, key=lambda k: self.rest[k, 1])
            if self.neck < 0 and self.parents[head] >= 0:
                self.neck = int(self.parents[head])
            head_inst = self.add({head: 1}, {head: 1}, (0.085 * s, 0.1 * s, 0.095 * s),
                                 (0.085 * s, 0.1 * s, 0.095 * s), skin, sa=side_sh, sb=side_sh)
            head_caps = head_inst
        self.head = head
        return head_caps, head_inst

    def feet(self) -> list[list[int]]:
        """The joints of each foot (ankle + toes), else the lowest leaves below the median."""
        cats, rest = self.cats, self.rest
        feet: list[list[int]] = []
        for j in range(self.J):
            if cats[j] == "ankle":
                feet.append([j] + [k for k in self.ch[j] if cats[k] == "toe"])
        if not feet:
            low = sorted(self.leaves, key=lambda k: rest[k, 1])[:2]
            feet = [[k] for k in low if rest[k, 1] < np.median(rest[:, 1])]
        return feet
