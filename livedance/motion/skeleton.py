"""A humanoid skeleton: hierarchy, rest offsets, Euler orders and forward kinematics.

World axes (as in BVH and Blender's BVH importer): **Y up**, the character faces **+Z**, its left
is **+X**; lengths in metres.  The rest pose (all joint rotations zero) stands upright with the
legs straight, the arms hanging at the sides (palms in, thumbs forward) and the feet forward.

Joints (24 points; the 5 end sites carry no rotation): ``Hips`` (root, midway between the hip
joint centres) → ``LeftUpLeg`` (hip) → ``LeftLeg`` (knee) → ``LeftFoot`` (ankle) → ``LeftToe``
(end), the same on the right, ``Spine`` (pelvis centre) → ``Spine1`` (lower thorax) → ``Neck``
(base of the neck) → ``Head`` (head centre) → ``HeadTop`` (end); ``LeftShoulder`` (clavicle,
from the neck base) → ``LeftArm`` (shoulder) → ``LeftForeArm`` (elbow) → ``LeftHand`` (wrist) →
``LeftHandEnd`` (end, knuckles), the same on the right.

A pose frame ("angles") is ``(n_dof,) = 3 + 3 * n_rot`` = 60 values: root translation (m), then
for each rotating joint in :attr:`Skeleton.rot_joints` order its Euler angles (rad) in that
joint's order (:attr:`Skeleton.orders`), parent-relative.  This matches the channel layout of
the BVH files written by :mod:`livedance.motion.bvh`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from livedance.motion.rotations import euler_matrices

#: (name, parent name or None, canonical rest offset from the parent in m, Euler order or None
#: for an end site).  Orders keep each joint's middle angle far from gimbal lock: chosen on the
#: ChoreoNet capture with ``bench/euler_orders.py`` (the same order for left and right, yaw first
#: for the root, ties broken by putting the largest anatomical motion first).
JOINTS: list[tuple[str, str | None, tuple[float, float, float], str | None]] = [
    ("Hips", None, (0.0, 0.0, 0.0), "YXZ"),
    ("LeftUpLeg", "Hips", (0.09, 0.0, 0.0), "XZY"),
    ("LeftLeg", "LeftUpLeg", (0.0, -0.42, 0.0), "XZY"),
    ("LeftFoot", "LeftLeg", (0.0, -0.41, 0.0), "XYZ"),
    ("LeftToe", "LeftFoot", (0.0, -0.05, 0.14), None),
    ("RightUpLeg", "Hips", (-0.09, 0.0, 0.0), "XZY"),
    ("RightLeg", "RightUpLeg", (0.0, -0.42, 0.0), "XZY"),
    ("RightFoot", "RightLeg", (0.0, -0.41, 0.0), "XYZ"),
    ("RightToe", "RightFoot", (0.0, -0.05, 0.14), None),
    ("Spine", "Hips", (0.0, 0.08, -0.03), "YZX"),
    ("Spine1", "Spine", (0.0, 0.20, 0.0), "YZX"),
    ("Neck", "Spine1", (0.0, 0.22, 0.0), "YZX"),
    ("Head", "Neck", (0.0, 0.17, 0.0), "YZX"),
    ("HeadTop", "Head", (0.0, 0.10, 0.0), None),
    ("LeftShoulder", "Spine1", (0.0, 0.22, 0.0), "YZX"),
    ("LeftArm", "LeftShoulder", (0.17, 0.0, 0.0), "XZY"),
    ("LeftForeArm", "LeftArm", (0.0, -0.29, 0.0), "XZY"),
    ("LeftHand", "LeftForeArm", (0.0, -0.26, 0.0), "YXZ"),
    ("LeftHandEnd", "LeftHand", (0.0, -0.08, 0.0), None),
    ("RightShoulder", "Spine1", (0.0, 0.22, 0.0), "YZX"),
    ("RightArm", "RightShoulder", (-0.17, 0.0, 0.0), "XZY"),
    ("RightForeArm", "RightArm", (0.0, -0.29, 0.0), "XZY"),
    ("RightHand", "RightForeArm", (0.0, -0.26, 0.0), "YXZ"),
    ("RightHandEnd", "RightHand", (0.0, -0.08, 0.0), None),
]


@dataclass
class Skeleton:
    """A kinematic tree.

    ``names`` (J,), ``parents`` (J,) int (-1 for the root; parents precede children),
    ``offsets`` (J, 3) m rest offsets from the parent in the parent's frame, ``orders`` (J,)
    Euler order per joint (``""`` for an end site).  ``name`` identifies the subject.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    orders: list[str]
    name: str = "canonical"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.parents = np.asarray(self.parents, int)
        self.offsets = np.asarray(self.offsets, float).reshape(-1, 3)
        n = len(self.names)
        if not (len(self.parents) == len(self.offsets) == len(self.orders) == n):
            raise ValueError("names, parents, offsets and orders must have the same length")
        if n == 0 or self.parents[0] != -1 or np.any(self.parents[1:] >= np.arange(1, n)):
            raise ValueError("parents must list the root first and each parent before its child")
        if not self.orders[0]:
            raise ValueError("the root must have rotation channels")

    # --- structure --------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def rot_joints(self) -> np.ndarray:
        """Indices of the joints with rotation channels (all but the end sites)."""
        return np.array([i for i, o in enumerate(self.orders) if o], int)

    @property
    def n_dof(self) -> int:
        """Values per pose frame: the root translation and 3 angles per rotating joint."""
        return 3 + 3 * sum(1 for o in self.orders if o)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def children(self, j: int) -> list[int]:
        return [int(i) for i in np.nonzero(self.parents == j)[0]]

    def channel_names(self) -> list[str]:
        """Names of the ``n_dof`` values of a pose frame, e.g. ``"LeftArm.Zrotation"``."""
        out = [f"{self.names[0]}.{a}position" for a in "XYZ"]
        for j in self.rot_joints:
            out += [f"{self.names[j]}.{a}rotation" for a in self.orders[j]]
        return out

    def bone_lengths(self) -> np.ndarray:
        """``(J,)`` length of the bone into each joint (0 for the root)."""
        return np.linalg.norm(self.offsets, axis=1)

    def height(self) -> float:
        """Rest-pose height from the lowest to the highest joint (m)."""
        p = self.rest_positions()
        return float(p[:, 1].max() - p[:, 1].min())

    # --- kinematics ----------------------------------------------------------------------
    def split(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pose frames ``(n, n_dof)`` → root translation ``(n, 3)`` and local rotation
        matrices ``(n, J, 3, 3)`` (identity for end sites)."""
        a = np.atleast_2d(np.asarray(angles, float))
        if a.shape[-1] != self.n_dof:
            raise ValueError(f"expected {self.n_dof} values per frame, got {a.shape[-1]}")
        n = len(a)
        rot = np.broadcast_to(np.eye(3), (n, self.n_joints, 3, 3)).copy()
        js, orders = self._rotating()
        rot[:, js] = euler_matrices(a[:, 3:].reshape(n, -1, 3), orders)  # one call
        return a[:, :3], rot

    def _structure(self, what: str, make):
        """``make()`` cached per tree (parents and Euler orders): the kinematics of a live
        stream ask for the same plan at every block."""
        cache = self.__dict__.setdefault("_plans", {})
        key = (what, self.parents.tobytes(), tuple(self.orders))
        if key not in cache:
            cache[key] = make()
        return cache[key]

    def _rotating(self) -> tuple[np.ndarray, tuple[str, ...]]:
        """The rotating joints and their Euler orders (cached)."""
        def make():
            js = self.rot_joints
            return js, tuple(self.orders[j] for j in js)
        return self._structure("rotating", make)

    def fk(self, angles: np.ndarray, return_rotations: bool = False):
        """Forward kinematics: pose frames ``(n, n_dof)`` → joint world positions
        ``(n, J, 3)`` in m (and world rotations ``(n, J, 3, 3)`` if asked)."""
        root, local = self.split(angles)
        return self.fk_matrices(root, local, return_rotations)

    def fk_joints(self, angles: np.ndarray, joints) -> np.ndarray:
        """World positions ``(n, len(joints), 3)`` m of some joints only, for pose frames
        ``angles (n, n_dof)``: FK along their chains, cheaper than :meth:`fk` when a few joints
        are needed (e.g. the feet).  The chains' rotations come from one
        :func:`~livedance.motion.rotations.euler_matrices` call and the chains are walked
        depth by depth, all joints of a depth in one batched product (the two legs at once),
        with the same products as joint by joint (the same values, to the bit)."""
        a = np.atleast_2d(np.asarray(angles, float))
        n = len(a)
        key = joints if type(joints) is tuple else tuple(int(j) for j in joints)
        cols, orders, n_slots, levels, out = self._chain_plan(key)
        R = euler_matrices(a[:, cols].reshape(n, len(orders), 3), orders)
        world = np.empty((n, n_slots, 3, 3))
        pos = np.empty((n, n_slots, 3))
        world[:, 0] = R[:, 0]  # the root's rotation comes first
        pos[:, 0] = a[:, :3]
        for js, ps, off, wr, pr, kr, ws, pst in levels:
            pos[:, js] = pos[:, ps] + (world[:, ps] @ off)[..., 0]
            if wr is not None:  # the rotating joints with children on the chains
                world[:, wr] = world[:, pr] @ R[:, kr]
            if ws is not None:  # joints without rotation with children on the chains
                world[:, ws] = world[:, pst]
        return pos[:, out]

    def _chain_plan(self, joints: tuple[int, ...]):
        """How :meth:`fk_joints` walks the chains to ``joints`` (cached per tuple of joints).

        The chains' joints get slots in the working arrays, depth by depth (the root in slot
        0), rotating joints first in each depth; the plan is the channel columns and Euler
        orders of the rotating joints (in slot order, so the root's is first), the number of
        slots, per depth below the root ``(slots, parent slots, offsets (k, 3, 1), slots,
        parent slots and rotation places of the rotating joints with children, slots and
        parent slots of the other joints with children)`` (slices where they are contiguous,
        ``None`` where there are none), and the slots of ``joints``."""
        cache = self.__dict__.setdefault("_chain_plans", {})
        if joints not in cache:
            need: set[int] = set()
            for j in joints:
                while j >= 0 and j not in need:
                    need.add(int(j))
                    j = int(self.parents[j])
            chain = sorted(need)
            kof = {int(j): k for k, j in enumerate(self.rot_joints)}
            depth = {0: 0}
            for j in chain[1:]:
                depth[j] = depth[int(self.parents[j])] + 1
            by_depth = [sorted((j for j in chain if depth[j] == d), key=lambda j: j not in kof)
                        for d in range(max(depth.values()) + 1)]
            order = [j for js in by_depth for j in js]  # joints in slot order
            slot = {j: i for i, j in enumerate(order)}
            rot = [j for j in order if j in kof]
            cols = np.concatenate([np.arange(3 + 3 * kof[j], 6 + 3 * kof[j]) for j in rot])
            parent_of = {int(self.parents[j]) for j in chain}
            levels = []
            for js in by_depth[1:]:
                par = [slot[int(self.parents[j])] for j in js]
                wr = [j for j in js if j in kof and j in parent_of]
                ws = [j for j in js if j not in kof and j in parent_of]
                pr = [slot[int(self.parents[j])] for j in wr]
                pst = [slot[int(self.parents[j])] for j in ws]
                levels.append((_index([slot[j] for j in js]), _index(par),
                               self.offsets[js][:, :, None].copy(),
                               _index([slot[j] for j in wr]), _index(pr),
                               _index([rot.index(j) for j in wr]),
                               _index([slot[j] for j in ws]), _index(pst)))
            cache[joints] = (cols, tuple(self.orders[j] for j in rot), len(order), levels,
                             _index([slot[j] for j in joints]))
        return cache[joints]

    def fk_matrices(self, root: np.ndarray, local: np.ndarray, return_rotations: bool = False):
        """FK from root translation ``(n, 3)`` and local rotations ``(n, J, 3, 3)``."""
        n = len(root)
        world = np.empty((n, self.n_joints, 3, 3))
        pos = np.empty((n, self.n_joints, 3))
        world[:, 0] = local[:, 0]
        pos[:, 0] = root
        for js, ps in self._levels():  # one batched product per depth of the tree
            wp = world[:, ps]
            world[:, js] = wp @ local[:, js]
            pos[:, js] = pos[:, ps] + np.einsum("njab,jb->nja", wp, self.offsets[js])
        return (pos, world) if return_rotations else pos

    def _levels(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Joints by depth below the root, with their parents: ``[(joints, parents), …]``."""
        def make():
            depth = np.zeros(self.n_joints, int)
            for j in range(1, self.n_joints):
                depth[j] = depth[self.parents[j]] + 1
            return [(np.flatnonzero(depth == d), self.parents[depth == d])
                    for d in range(1, int(depth.max()) + 1)]
        return self._structure("levels", make)

    def hip_height(self) -> float:
        """Rest-pose height of the root above the lowest joint (m)."""
        p = self.rest_positions()
        return float(p[0, 1] - p[:, 1].min())

    def retarget(self, angles: np.ndarray, source: Skeleton) -> np.ndarray:
        """Pose frames of ``source`` for this skeleton: joint angles unchanged, the root
        translation scaled by the ratio of hip heights so the feet stay on the floor."""
        a = np.array(angles, float, copy=True)
        a[..., :3] *= self.hip_height() / source.hip_height()
        return a

    def rest_positions(self) -> np.ndarray:
        """``(J, 3)`` joint positions of the rest pose with the root at the origin."""
        return self.fk(np.zeros(self.n_dof))[0]

    def zero_pose(self, n: int = 1) -> np.ndarray:
        """``(n, n_dof)`` rest-pose frames with the root at rest height above the floor."""
        a = np.zeros((n, self.n_dof))
        a[:, 1] = -self.rest_positions()[:, 1].min()
        return a

    # --- persistence (JSON, no pickle) ---------------------------------------------------------
    def to_dict(self) -> dict:
        return {"name": self.name, "names": list(self.names), "parents": self.parents.tolist(),
                "offsets": np.round(self.offsets, 6).tolist(), "orders": list(self.orders),
                "meta": self.meta}

    @classmethod
    def from_dict(cls, d: dict) -> Skeleton:
        return cls(list(d["names"]), np.array(d["parents"]), np.array(d["offsets"]),
                   list(d["orders"]), d.get("name", "canonical"), dict(d.get("meta", {})))

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    def with_offsets(self, offsets: np.ndarray, name: str) -> Skeleton:
        return Skeleton(list(self.names), self.parents.copy(), np.asarray(offsets, float),
                        list(self.orders), name, {})

    def mirror_index(self) -> np.ndarray:
        """``(J,)`` index of each joint's left/right mirror (itself for centre joints)."""
        out = []
        for nm in self.names:
            m = nm.replace("Left", "#").replace("Right", "Left").replace("#", "Right")
            out.append(self.names.index(m) if m in self.names else self.names.index(nm))
        return np.array(out, int)


def canonical_skeleton() -> Skeleton:
    """The default skeleton (adult proportions, ~1.72 m) with the hierarchy of :data:`JOINTS`.

    :func:`livedance.motion.mocap.average_skeleton` replaces its offsets with the mean bone
    lengths of captured subjects; this one is used when no capture is at hand.
    """
    names = [j[0] for j in JOINTS]
    parents = [-1 if j[1] is None else names.index(j[1]) for j in JOINTS]
    return Skeleton(names, np.array(parents), np.array([j[2] for j in JOINTS]),
                    [j[3] or "" for j in JOINTS])


def _index(ix: list[int]):
    """An index over the slots of :meth:`Skeleton.fk_joints`: ``None`` for none, a slice
    when contiguous (a view, no copy), a length-1 slice that broadcasts when all are the same
    slot, else an index array."""
    if not ix:
        return None
    if all(i == ix[0] for i in ix):
        return slice(ix[0], ix[0] + 1)
    if ix == list(range(ix[0], ix[0] + len(ix))):
        return slice(ix[0], ix[0] + len(ix))
    return np.array(ix)
